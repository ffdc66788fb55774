//! The transfer report: which families were held out and which were trained on, the seeds, and every
//! test set's figures (held-out beside in-family), written as `report.json` and `report.md`.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use serde::Serialize;

use super::idle::IdleTally;
use crate::eval::clips::ClipOutcome;
use crate::eval::report::{BundleInfo, Model, ModelReport, ReportError, StreamsReport};
use crate::gesture::Gesture;
use crate::synth::families::PerformanceFamily;
use crate::synth::{Degrade, Families, SynthClip};

/// One axis: the families on each side, and those on both (not held out).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AxisSplit {
    pub axis: String,
    pub train: Vec<String>,
    pub holdout: Vec<String>,
    pub overlap: Vec<String>,
}

/// False commands in one kind of idle activity.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IdleRow {
    pub what: String,
    pub kind: String,
    pub family: Option<String>,
    /// Whether the activity's family was in training (`None` for hovering and swimming, which every set
    /// has).
    pub in_training: Option<bool>,
    pub idle_min: f64,
    pub false_commands: usize,
    pub per_10min: Option<f64>,
    /// Fired labels and counts.
    pub fired: BTreeMap<String, usize>,
}

/// Recall of one sign form.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FormRow {
    /// `LEFT:thumb`.
    pub form: String,
    pub family: String,
    pub in_training: bool,
    pub clips: usize,
    /// Share of the form's clips each model classified correctly.
    pub recall: BTreeMap<String, f64>,
}

/// One test set.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SetReport {
    pub name: String,
    /// Spec of its families (`synth::Families::parse` reads it).
    pub families: String,
    /// Axes on which it leaves the training families.
    pub held_out_axes: Vec<String>,
    pub data_seed: u64,
    pub clips: usize,
    pub models: BTreeMap<String, ModelReport>,
    pub streams: Option<StreamsReport>,
    pub false_commands_per_10min_idle: Option<f64>,
    /// The same without the false STOPs (a STOP halts the vehicle; every other command may move it).
    pub false_non_stop_per_10min_idle: Option<f64>,
    pub idle: Vec<IdleRow>,
    pub forms: Vec<FormRow>,
}

/// Everything in a transfer run's `report.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TransferReport {
    pub protocol: String,
    pub train_families: String,
    pub holdout_families: String,
    pub axes: Vec<AxisSplit>,
    /// Seed of the generated training set (absent with a given bundle).
    pub train_data_seed: Option<u64>,
    /// Seed of every test set (the same divers and clip keys; only the families differ).
    pub test_data_seed: u64,
    /// Seed of the training itself (absent with a given bundle).
    pub training_seed: Option<u64>,
    pub train_clips: Option<usize>,
    pub train_recordings: Option<usize>,
    pub bundle: BundleInfo,
    pub trained: bool,
    pub training_seconds: Option<f64>,
    pub config_source: String,
    pub config_hash: String,
    pub sets: Vec<SetReport>,
    pub notes: Vec<String>,
    pub seconds: f64,
    pub command: String,
}

fn perf_seen(train: &Families, family: PerformanceFamily, classic_form: bool) -> bool {
    train.performances.contains(&family)
        || (classic_form && train.performances.contains(&PerformanceFamily::Classic))
}

/// Recall per sign form over a set's clips.
pub(super) fn form_rows(clips: &[SynthClip], outcomes: &[ClipOutcome], train: &Families) -> Vec<FormRow> {
    struct Acc {
        family: PerformanceFamily,
        classic: bool,
        clips: usize,
        correct: BTreeMap<String, usize>,
    }
    let mut by: BTreeMap<String, Acc> = BTreeMap::new();
    for (c, o) in clips.iter().zip(outcomes) {
        let Some(form) = c.form else { continue };
        let family = if c.performance.is_some() {
            form.family()
        } else {
            PerformanceFamily::Classic
        };
        let acc = by.entry(form.id(c.gesture)).or_insert(Acc {
            family,
            classic: form.is_classic(),
            clips: 0,
            correct: BTreeMap::new(),
        });
        acc.clips += 1;
        for (m, g) in &o.predicted {
            *acc.correct.entry(m.key().to_string()).or_default() += (*g == o.truth) as usize;
        }
    }
    by.into_iter()
        .map(|(form, a)| FormRow {
            form,
            family: a.family.name().to_string(),
            in_training: perf_seen(train, a.family, a.classic),
            clips: a.clips,
            recall: a
                .correct
                .into_iter()
                .map(|(m, k)| (m, k as f64 / a.clips.max(1) as f64))
                .collect(),
        })
        .collect()
}

/// One row per activity, hovering and swimming first.
pub(super) fn idle_rows(tallies: &[IdleTally], train: &Families) -> Vec<IdleRow> {
    let mut rows: Vec<IdleRow> = tallies
        .iter()
        .map(|t| {
            let idle_min = t.idle_frames as f64 / t.fps / 60.0;
            IdleRow {
                what: t.what.clone(),
                kind: t.kind.to_string(),
                family: t.family.map(str::to_string),
                in_training: t.family.map(|f| train.activities.iter().any(|a| a.name() == f)),
                idle_min,
                false_commands: t.false_commands,
                per_10min: (idle_min > 0.0).then(|| t.false_commands as f64 / idle_min * 10.0),
                fired: t.fired.iter().map(|(g, n)| (g.name().to_string(), *n)).collect(),
            }
        })
        .collect();
    let order = |r: &IdleRow| match r.kind.as_str() {
        "hover" => 0,
        "swim" => 1,
        _ => 2,
    };
    rows.sort_by(|a, b| order(a).cmp(&order(b)).then(a.what.cmp(&b.what)));
    rows
}

/// The families on each side of every axis.
pub fn axis_splits(train: &Families, holdout: &Families) -> Vec<AxisSplit> {
    fn split(axis: &str, t: Vec<String>, h: Vec<String>) -> AxisSplit {
        let overlap = t.iter().filter(|x| h.contains(x)).cloned().collect();
        AxisSplit {
            axis: axis.to_string(),
            train: t,
            holdout: h,
            overlap,
        }
    }
    let perf = |f: &Families| f.performances.iter().map(|p| p.name().to_string()).collect();
    let cam = |f: &Families| f.cameras.iter().map(|p| p.name().to_string()).collect();
    let noise = |f: &Families| {
        f.noise_models(Degrade::Tank)
            .iter()
            .map(|p| p.name().to_string())
            .collect()
    };
    let act = |f: &Families| f.activities.iter().map(|p| p.name().to_string()).collect();
    vec![
        split("perf", perf(train), perf(holdout)),
        split("camera", cam(train), cam(holdout)),
        split("noise", noise(train), noise(holdout)),
        split("activity", act(train), act(holdout)),
    ]
}

fn acc(set: &SetReport, m: Model) -> String {
    set.models
        .get(m.key())
        .map_or_else(|| "-".into(), |r| format!("{:.3}", r.accuracy.mean))
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "n/a".to_string(), |x| format!("{x:.digits$}"))
}

impl TransferReport {
    pub fn set(&self, name: &str) -> Option<&SetReport> {
        self.sets.iter().find(|s| s.name == name)
    }

    /// Write `report.json` and `report.md` into `dir`.
    pub fn write(&self, dir: &Path) -> Result<(), ReportError> {
        let io = |path: std::path::PathBuf| move |source| ReportError::Io { path, source };
        std::fs::create_dir_all(dir).map_err(io(dir.to_path_buf()))?;
        let path = dir.join("report.json");
        let json = serde_json::to_string_pretty(self)?;
        std::fs::write(&path, json + "\n").map_err(io(path.clone()))?;
        let path = dir.join("report.md");
        std::fs::write(&path, self.markdown()).map_err(io(path.clone()))?;
        Ok(())
    }

    /// The per-set table for the terminal.
    pub fn summary_table(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "{:<26} {:>6} {:>7} {:>7} {:>7} {:>8} {:>9} {:>14} {:>14}",
            "test set", "clips", "fused", "ST-TR", "MLP", "dynamic", "detected", "false/10min", "not STOP"
        );
        for set in &self.sets {
            let dynamic = set
                .models
                .get(Model::Fused.key())
                .map_or_else(|| "-".into(), |r| format!("{:.3}", r.dynamic.accuracy.mean));
            let detected = set
                .streams
                .as_ref()
                .map_or_else(|| "-".into(), |st| format!("{}/{}", st.detected, st.events));
            let _ = writeln!(
                s,
                "{:<26} {:>6} {:>7} {:>7} {:>7} {:>8} {:>9} {:>14} {:>14}",
                set.name,
                set.clips,
                acc(set, Model::Fused),
                acc(set, Model::Sttr),
                acc(set, Model::Mlp),
                dynamic,
                detected,
                opt(set.false_commands_per_10min_idle, 2),
                opt(set.false_non_stop_per_10min_idle, 2)
            );
        }
        s
    }

    /// `report.md`.
    pub fn markdown(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "# DiverLink transfer evaluation (held-out families)\n");
        let _ = writeln!(s, "- training families: `{}`", self.train_families);
        let _ = writeln!(s, "- held-out families: `{}`", self.holdout_families);
        let _ = writeln!(
            s,
            "- bundle: `{}` (sha256 {}){}",
            self.bundle.dir,
            self.bundle.hash,
            if self.trained {
                format!(
                    ", trained here in {:.0} s on {} clips and {} recordings",
                    self.training_seconds.unwrap_or(0.0),
                    self.train_clips.unwrap_or(0),
                    self.train_recordings.unwrap_or(0)
                )
            } else {
                ", given (not trained here)".to_string()
            }
        );
        let _ = writeln!(
            s,
            "- seeds: training data {}, test data {}, training {}",
            opt_u(self.train_data_seed),
            self.test_data_seed,
            opt_u(self.training_seed)
        );
        let _ = writeln!(
            s,
            "- engine config: {} (sha256 {})",
            self.config_source, self.config_hash
        );
        let _ = writeln!(s, "- command: `{}` ({:.1} s)", self.command, self.seconds);
        for n in &self.notes {
            let _ = writeln!(s, "- note: {n}");
        }
        let _ = writeln!(
            s,
            "\n## Families\n\n| axis | in training | held out | on both sides |\n|---|---|---|---|"
        );
        for a in &self.axes {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} |",
                a.axis,
                a.train.join(", "),
                a.holdout.join(", "),
                if a.overlap.is_empty() {
                    "-".to_string()
                } else {
                    a.overlap.join(", ")
                }
            );
        }
        let _ = writeln!(
            s,
            "\n## Test sets (held-out figures beside in-family ones)\n\n| test set | held-out axes | clips | fused acc. | ST-TR acc. | MLP acc. | fused macro F1 | fused static | fused dynamic | events detected | command precision | false commands / 10 min idle | of them not STOP | idle min |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
        );
        for set in &self.sets {
            let f = set.models.get(Model::Fused.key());
            let st = set.streams.as_ref();
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                set.name,
                if set.held_out_axes.is_empty() {
                    "none".to_string()
                } else {
                    set.held_out_axes.join(", ")
                },
                set.clips,
                acc(set, Model::Fused),
                acc(set, Model::Sttr),
                acc(set, Model::Mlp),
                f.map_or_else(|| "-".into(), |r| format!("{:.3}", r.macro_f1.mean)),
                f.map_or_else(|| "-".into(), |r| format!("{:.3}", r.static_.accuracy.mean)),
                f.map_or_else(|| "-".into(), |r| format!("{:.3}", r.dynamic.accuracy.mean)),
                st.map_or_else(|| "-".into(), |st| format!("{} / {}", st.detected, st.events)),
                opt(st.and_then(|st| st.command_precision), 3),
                opt(set.false_commands_per_10min_idle, 2),
                opt(set.false_non_stop_per_10min_idle, 2),
                st.map_or_else(|| "-".into(), |st| format!("{:.1}", st.idle_s / 60.0)),
            );
        }
        self.per_class(&mut s);
        for set in &self.sets {
            self.set_details(&mut s, set);
        }
        s
    }

    fn per_class(&self, s: &mut String) {
        let _ = write!(s, "\n## Fused recall per class\n\n| class | kind |");
        for set in &self.sets {
            let _ = write!(s, " {} |", set.name);
        }
        let _ = writeln!(s, "\n|---|---|{}", "---|".repeat(self.sets.len()));
        for g in Gesture::SDG11 {
            let _ = write!(s, "| {} | {} |", g.name(), g.default_kind());
            for set in &self.sets {
                let r = set
                    .models
                    .get(Model::Fused.key())
                    .and_then(|m| m.per_class.get(g.name()))
                    .map_or_else(|| "-".into(), |c| format!("{:.2}", c.recall));
                let _ = write!(s, " {r} |");
            }
            let _ = writeln!(s);
        }
    }

    fn set_details(&self, s: &mut String, set: &SetReport) {
        let _ = writeln!(
            s,
            "\n## {}: `{}` (data seed {})\n",
            set.name, set.families, set.data_seed
        );
        if !set.forms.is_empty() {
            let _ = writeln!(
                s,
                "Recall per sign form:\n\n| form | family | in training | clips | fused | ST-TR | MLP |\n|---|---|---|---|---|---|---|"
            );
            for f in &set.forms {
                let r = |m: Model| {
                    f.recall
                        .get(m.key())
                        .map_or_else(|| "-".into(), |x| format!("{x:.2}"))
                };
                let _ = writeln!(
                    s,
                    "| {} | {} | {} | {} | {} | {} | {} |",
                    f.form,
                    f.family,
                    if f.in_training { "yes" } else { "no" },
                    f.clips,
                    r(Model::Fused),
                    r(Model::Sttr),
                    r(Model::Mlp)
                );
            }
        }
        if !set.idle.is_empty() {
            let _ = writeln!(
                s,
                "\nFalse commands by what the diver did between signals:\n\n| activity | family | in training | idle min | false commands | per 10 min | fired |\n|---|---|---|---|---|---|---|"
            );
            for r in &set.idle {
                let fired: Vec<String> = r.fired.iter().map(|(g, n)| format!("{g} x{n}")).collect();
                let _ = writeln!(
                    s,
                    "| {} | {} | {} | {:.1} | {} | {} | {} |",
                    r.what,
                    r.family.as_deref().unwrap_or("-"),
                    match r.in_training {
                        Some(true) => "yes",
                        Some(false) => "no",
                        None => "-",
                    },
                    r.idle_min,
                    r.false_commands,
                    opt(r.per_10min, 2),
                    if fired.is_empty() {
                        "-".to_string()
                    } else {
                        fired.join(", ")
                    }
                );
            }
        }
    }
}

fn opt_u(v: Option<u64>) -> String {
    v.map_or_else(|| "-".to_string(), |x| x.to_string())
}
