//! The evaluation report: figures aggregated over runs, written as `report.json` and `report.md`, and
//! the terminal summary.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::eval::transfer::check::FamilyCheck;
use serde::{Deserialize, Serialize};

use super::metrics::{Confusion, MeanStd};
use super::streams::StreamMetrics;
use crate::gesture::{Gesture, Kind};

/// The models an evaluation compares, in report order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Model {
    Sttr,
    Mlp,
    Lstm,
    Fused,
}

impl Model {
    pub const ALL: [Model; 4] = [Model::Sttr, Model::Mlp, Model::Lstm, Model::Fused];

    /// Key in `report.json`.
    pub fn key(self) -> &'static str {
        match self {
            Model::Sttr => "sttr",
            Model::Mlp => "mlp",
            Model::Lstm => "lstm",
            Model::Fused => "fused",
        }
    }

    /// Name for people.
    pub fn title(self) -> &'static str {
        match self {
            Model::Sttr => "ST-TR alone",
            Model::Mlp => "MLP alone (pooled frames)",
            Model::Lstm => "LSTM",
            Model::Fused => "Fused engine",
        }
    }
}

/// Errors writing a report.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("cannot write {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("cannot serialise the report: {0}")]
    Json(#[from] serde_json::Error),
}

/// Precision and recall of one class, averaged over runs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ClassFigures {
    pub precision: f64,
    pub recall: f64,
    pub f1: f64,
    /// Test clips of this class, summed over runs.
    pub support: u64,
}

/// Figures of one class group (static or dynamic gestures).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GroupFigures {
    pub accuracy: MeanStd,
    pub macro_f1: MeanStd,
}

/// One model's figures over all runs: the `M` of `report.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelReport {
    pub accuracy: MeanStd,
    pub macro_f1: MeanStd,
    pub weighted_f1: MeanStd,
    pub per_class: BTreeMap<String, ClassFigures>,
    #[serde(rename = "static")]
    pub static_: GroupFigures,
    pub dynamic: GroupFigures,
    /// Test clips per run.
    pub clips_per_run: Vec<u64>,
    /// Confusion matrix summed over runs, rows true / columns predicted, in `classes` order.
    pub confusion: Vec<Vec<u64>>,
    pub classes: Vec<String>,
}

impl ModelReport {
    /// Aggregate one confusion matrix per run.
    pub fn from_runs(runs: &[Confusion]) -> ModelReport {
        let figure = |f: &dyn Fn(&Confusion) -> f64| MeanStd::of(&runs.iter().map(f).collect::<Vec<_>>());
        let group = |kind: Kind| GroupFigures {
            accuracy: figure(&|c| c.group_accuracy(kind)),
            macro_f1: figure(&|c| c.group_macro_f1(kind)),
        };
        let mut pooled = Confusion::new();
        for c in runs {
            pooled.merge(c);
        }
        let mut per_class = BTreeMap::new();
        for g in Gesture::ALL {
            if g == Gesture::None && pooled.support(g) == 0 {
                continue;
            }
            let scores: Vec<_> = runs.iter().map(|c| c.class_scores(g)).collect();
            let mean = |f: &dyn Fn(&super::metrics::ClassScores) -> f64| {
                if scores.is_empty() {
                    0.0
                } else {
                    scores.iter().map(f).sum::<f64>() / scores.len() as f64
                }
            };
            per_class.insert(
                g.name().to_string(),
                ClassFigures {
                    precision: mean(&|s| s.precision),
                    recall: mean(&|s| s.recall),
                    f1: mean(&|s| s.f1),
                    support: pooled.support(g),
                },
            );
        }
        ModelReport {
            accuracy: figure(&|c| c.accuracy()),
            macro_f1: figure(&|c| c.macro_f1()),
            weighted_f1: figure(&|c| c.weighted_f1()),
            per_class,
            static_: group(Kind::Static),
            dynamic: group(Kind::Dynamic),
            clips_per_run: runs.iter().map(|c| c.total()).collect(),
            confusion: pooled.rows().to_vec(),
            classes: Gesture::ALL.iter().map(|g| g.name().to_string()).collect(),
        }
    }

    /// The summed confusion matrix back as a [`Confusion`].
    pub fn pooled_confusion(&self) -> Confusion {
        let mut c = Confusion::new();
        for (t, row) in self.confusion.iter().enumerate() {
            for (p, n) in row.iter().enumerate() {
                if let (Some(tg), Some(pg)) = (Gesture::from_index(t), Gesture::from_index(p)) {
                    for _ in 0..*n {
                        c.add(tg, pg);
                    }
                }
            }
        }
        c
    }
}

/// The `streams` block of `report.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StreamsReport {
    pub recordings: usize,
    pub events: usize,
    pub detected: usize,
    pub commands: usize,
    pub correct_commands: usize,
    pub wrong_commands: usize,
    pub false_idle_commands: usize,
    /// Of the false idle commands, the STOPs (they halt the vehicle; every other one may move it).
    #[serde(default)]
    pub false_idle_stops: usize,
    pub command_precision: Option<f64>,
    pub false_commands_per_min: Option<f64>,
    pub median_latency_s: Option<f64>,
    pub flicker_per_min: Option<f64>,
    pub none_share: Option<f64>,
    pub none_share_in_gestures: Option<f64>,
    /// Levenshtein accuracy of the fired command sequence against the true sign sequence (Köpüklü et
    /// al. 2019; `eval::streams::StreamMetrics::levenshtein_accuracy`); `null` without signs.
    #[serde(default)]
    pub levenshtein_accuracy: Option<f64>,
    /// Summed over recordings: signs, and edit distance between the command and sign sequences.
    #[serde(default)]
    pub signs: usize,
    #[serde(default)]
    pub edit_distance: usize,
    pub duration_s: f64,
    pub idle_s: f64,
    /// Seconds after a segment's end during which a command still counts for it.
    pub late_s: f64,
}

impl StreamsReport {
    pub fn new(m: &StreamMetrics, late_s: f64) -> StreamsReport {
        StreamsReport {
            recordings: m.recordings,
            events: m.events,
            detected: m.detected,
            commands: m.commands,
            correct_commands: m.correct_commands,
            wrong_commands: m.wrong_commands,
            false_idle_commands: m.false_idle_commands,
            false_idle_stops: m.false_idle_stops,
            command_precision: m.command_precision(),
            false_commands_per_min: m.false_commands_per_min(),
            median_latency_s: m.median_latency_s(),
            flicker_per_min: m.flicker_per_min(),
            none_share: m.none_share(),
            none_share_in_gestures: m.none_share_in_gestures(),
            levenshtein_accuracy: m.levenshtein_accuracy(),
            signs: m.sequences.iter().map(|q| q.truth).sum(),
            edit_distance: m.sequences.iter().map(|q| q.distance).sum(),
            duration_s: m.duration_s,
            idle_s: m.idle_s,
            late_s,
        }
    }
}

/// One point of a robustness sweep: accuracy per model at one corruption level.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepPoint {
    pub level: f64,
    pub accuracy: BTreeMap<String, f64>,
    pub macro_f1: BTreeMap<String, f64>,
}

/// The robustness sweeps (`--sweep`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SweepReport {
    /// Share of frames whose hands are removed.
    pub hand_dropout: Vec<SweepPoint>,
    /// Standard deviation of Gaussian noise on present keypoints (normalised image units).
    pub jitter: Vec<SweepPoint>,
}

/// A model bundle as the report identifies it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BundleInfo {
    pub dir: String,
    pub hash: String,
}

/// Everything in `report.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// The data root, or a description of the synthetic set.
    pub data: String,
    /// How train and test were separated.
    pub split: String,
    pub runs: usize,
    pub seeds: Vec<u64>,
    /// The evaluated bundle (`--bundle` or the default one); absent when each run trained its own.
    pub bundle: Option<BundleInfo>,
    /// Bundle hash of each run's freshly trained models.
    #[serde(default)]
    pub trained_bundles: Vec<String>,
    /// sha256 of the engine configuration's TOML, and where it came from.
    pub config_hash: String,
    pub config_source: String,
    pub layout: String,
    pub test_clips: usize,
    pub models: BTreeMap<String, ModelReport>,
    pub streams: Option<StreamsReport>,
    pub sweep: Option<SweepReport>,
    /// The evaluated (or first run's) bundle on synthetic families it was not trained on: how far the
    /// figures above carry to other divers, cameras and noise (`eval::transfer::check`).
    #[serde(default)]
    pub family_check: Option<FamilyCheck>,
    /// PNG files written next to the report.
    pub figures: Vec<String>,
    /// Things a reader must know (synthetic data, models left out, figures drawn without text, ...).
    pub notes: Vec<String>,
    pub seconds: f64,
    pub command: String,
}

impl Report {
    pub fn model(&self, m: Model) -> Option<&ModelReport> {
        self.models.get(m.key())
    }

    /// Write `report.json` and `report.md` into `dir`.
    pub fn write(&self, dir: &Path) -> Result<(), ReportError> {
        std::fs::create_dir_all(dir).map_err(|source| ReportError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
        let json = serde_json::to_string_pretty(self)?;
        let path = dir.join("report.json");
        std::fs::write(&path, json + "\n").map_err(|source| ReportError::Io { path, source })?;
        let path = dir.join("report.md");
        std::fs::write(&path, self.markdown()).map_err(|source| ReportError::Io { path, source })?;
        Ok(())
    }

    fn models_in_order(&self) -> impl Iterator<Item = (Model, &ModelReport)> {
        Model::ALL
            .into_iter()
            .filter_map(|m| self.model(m).map(|r| (m, r)))
    }

    /// The fused-vs-recognisers table for the terminal.
    pub fn summary_table(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "{:<27} {:>15} {:>15} {:>15} {:>9} {:>9}",
            "model", "accuracy", "macro F1", "weighted F1", "static", "dynamic"
        );
        for (m, r) in self.models_in_order() {
            let _ = writeln!(
                s,
                "{:<27} {:>15} {:>15} {:>15} {:>9.3} {:>9.3}",
                m.title(),
                pm(&r.accuracy),
                pm(&r.macro_f1),
                pm(&r.weighted_f1),
                r.static_.accuracy.mean,
                r.dynamic.accuracy.mean
            );
        }
        if let Some(st) = &self.streams {
            let _ = writeln!(
                s,
                "\nstreams: {} recordings, {}/{} events detected, command precision {}, false commands {}/min idle, \
                 median latency {} s, flicker {}/min, None share {}, Levenshtein accuracy {}",
                st.recordings,
                st.detected,
                st.events,
                opt(st.command_precision, 3),
                opt(st.false_commands_per_min, 3),
                opt(st.median_latency_s, 2),
                opt(st.flicker_per_min, 2),
                opt(st.none_share, 3),
                opt(st.levenshtein_accuracy, 3)
            );
        }
        s
    }

    /// `report.md`.
    pub fn markdown(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "# DiverLink evaluation\n");
        let _ = writeln!(s, "- data: `{}`", self.data);
        let _ = writeln!(
            s,
            "- layout: {}; test clips per run: {}",
            self.layout, self.test_clips
        );
        let _ = writeln!(s, "- split: {}", self.split);
        let seeds: Vec<String> = self.seeds.iter().map(|x| x.to_string()).collect();
        let _ = writeln!(s, "- runs: {} (seeds {})", self.runs, seeds.join(", "));
        match &self.bundle {
            Some(b) => {
                let _ = writeln!(s, "- bundle: `{}` (sha256 {})", b.dir, b.hash);
            }
            None => {
                let _ = writeln!(
                    s,
                    "- bundle: trained per run ({})",
                    self.trained_bundles.join(", ")
                );
            }
        }
        let _ = writeln!(
            s,
            "- engine config: {} (sha256 {})",
            self.config_source, self.config_hash
        );
        let _ = writeln!(s, "- command: `{}` ({:.1} s)", self.command, self.seconds);
        for n in &self.notes {
            let _ = writeln!(s, "- note: {n}");
        }
        let _ = writeln!(s, "\n## Clip classification (mean ± std over runs)\n");
        let _ = writeln!(
            s,
            "| model | accuracy | macro F1 | weighted F1 | static acc. | dynamic acc. |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|");
        for (m, r) in self.models_in_order() {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {} |",
                m.title(),
                pm(&r.accuracy),
                pm(&r.macro_f1),
                pm(&r.weighted_f1),
                pm(&r.static_.accuracy),
                pm(&r.dynamic.accuracy)
            );
        }
        let _ = writeln!(s, "\n## Per-class precision / recall (mean over runs)\n");
        let models: Vec<(Model, &ModelReport)> = self.models_in_order().collect();
        let _ = write!(s, "| class | kind |");
        for (m, _) in &models {
            let _ = write!(s, " {} P | {} R |", m.key(), m.key());
        }
        let _ = writeln!(s);
        let _ = writeln!(s, "|---|---|{}", "---|---|".repeat(models.len()));
        for g in Gesture::ALL {
            if !models.iter().any(|(_, r)| r.per_class.contains_key(g.name())) {
                continue;
            }
            let _ = write!(s, "| {} | {} |", g.name(), g.default_kind());
            for (_, r) in &models {
                match r.per_class.get(g.name()) {
                    Some(c) => {
                        let _ = write!(s, " {:.3} | {:.3} |", c.precision, c.recall);
                    }
                    None => {
                        let _ = write!(s, " - | - |");
                    }
                }
            }
            let _ = writeln!(s);
        }
        let _ = writeln!(
            s,
            "\n## Confusion matrices (summed over runs; rows true, columns predicted)\n"
        );
        for (m, r) in &models {
            let _ = writeln!(s, "### {}\n", m.title());
            let c = r.pooled_confusion();
            let classes: Vec<Gesture> = Gesture::ALL
                .into_iter()
                .filter(|g| *g != Gesture::None || c.support(*g) > 0 || c.predicted(*g) > 0)
                .collect();
            let _ = write!(s, "| true \\ pred |");
            for g in &classes {
                let _ = write!(s, " {} |", short(*g));
            }
            let _ = writeln!(s);
            let _ = writeln!(s, "|---|{}", "---|".repeat(classes.len()));
            for t in &classes {
                let _ = write!(s, "| {} |", t.name());
                for p in &classes {
                    let _ = write!(s, " {} |", c.count(*t, *p));
                }
                let _ = writeln!(s);
            }
            let png = format!("confusion_{}.png", m.key());
            if self.figures.contains(&png) {
                let _ = writeln!(s, "\n![{} confusion matrix]({png})", m.title());
            }
            let _ = writeln!(s);
        }
        if let Some(c) = &self.family_check {
            let _ = writeln!(s, "## How far to trust these figures\n");
            let _ = writeln!(
                s,
                "The figures above come from this data's own divers, cameras and noise. The same bundle on \
                 synthetic families it was not trained on:\n"
            );
            for line in c.lines() {
                let _ = writeln!(s, "    {line}");
            }
            let _ = writeln!(s);
        }
        if let Some(st) = &self.streams {
            let _ = writeln!(s, "## Continuous recordings (fused engine, streaming)\n");
            let _ = writeln!(s, "| figure | value |\n|---|---|");
            let _ = writeln!(
                s,
                "| recordings | {} ({:.1} min, {:.1} min idle) |",
                st.recordings,
                st.duration_s / 60.0,
                st.idle_s / 60.0
            );
            let _ = writeln!(s, "| gesture events detected | {} / {} |", st.detected, st.events);
            let _ = writeln!(
                s,
                "| commands (correct / wrong / false idle) | {} ({} / {} / {}) |",
                st.commands, st.correct_commands, st.wrong_commands, st.false_idle_commands
            );
            let _ = writeln!(s, "| command precision | {} |", opt(st.command_precision, 3));
            let _ = writeln!(
                s,
                "| false commands per idle minute | {} |",
                opt(st.false_commands_per_min, 3)
            );
            let _ = writeln!(
                s,
                "| of the false commands, STOPs (they halt the vehicle) | {} of {} |",
                st.false_idle_stops, st.false_idle_commands
            );
            let _ = writeln!(
                s,
                "| median latency from onset (s) | {} |",
                opt(st.median_latency_s, 3)
            );
            let _ = writeln!(s, "| label flicker per minute | {} |", opt(st.flicker_per_min, 2));
            let _ = writeln!(s, "| share of steps decided None | {} |", opt(st.none_share, 3));
            let _ = writeln!(
                s,
                "| ... inside gesture segments | {} |",
                opt(st.none_share_in_gestures, 3)
            );
            let _ = writeln!(
                s,
                "| Levenshtein accuracy (command sequence vs sign sequence) | {} ({} edits over {} signs) |",
                opt(st.levenshtein_accuracy, 3),
                st.edit_distance,
                st.signs
            );
            let _ = writeln!(
                s,
                "\nA command counts for a gesture event up to {} s after the segment ends. The Levenshtein \
                 accuracy (Köpüklü et al. 2019) ignores timing: per recording 1 - edits / signs, clipped at 0, \
                 averaged weighted by signs; a wrong, a repeated and a missed command each cost one edit.\n",
                st.late_s
            );
        }
        if let Some(sw) = &self.sweep {
            let _ = writeln!(s, "## Robustness sweep (accuracy on the test split)\n");
            for (name, points, png) in [
                (
                    "Hand drop-out (share of frames without hands)",
                    &sw.hand_dropout,
                    "sweep_hand_dropout.png",
                ),
                ("Keypoint jitter (sigma)", &sw.jitter, "sweep_jitter.png"),
            ] {
                if points.is_empty() {
                    continue;
                }
                let _ = writeln!(s, "### {name}\n");
                let keys: Vec<&String> = points[0].accuracy.keys().collect();
                let _ = write!(s, "| level |");
                for k in &keys {
                    let _ = write!(s, " {k} |");
                }
                let _ = writeln!(s, "\n|---|{}", "---|".repeat(keys.len()));
                for p in points {
                    let _ = write!(s, "| {} |", p.level);
                    for k in &keys {
                        let _ = write!(s, " {:.3} |", p.accuracy.get(*k).copied().unwrap_or(f64::NAN));
                    }
                    let _ = writeln!(s);
                }
                if self.figures.iter().any(|f| f == png) {
                    let _ = writeln!(s, "\n![{name}]({png})");
                }
                let _ = writeln!(s);
            }
        }
        s
    }
}

fn short(g: Gesture) -> &'static str {
    match g {
        Gesture::Ascend => "ASC",
        Gesture::Descend => "DESC",
        Gesture::Me => "ME",
        Gesture::Stop => "STOP",
        Gesture::Right => "RIGHT",
        Gesture::BuddyUp => "BUDDY",
        Gesture::FollowMe => "FOLLOW",
        Gesture::Okay => "OK",
        Gesture::Left => "LEFT",
        Gesture::You => "YOU",
        Gesture::Level => "LEVEL",
        Gesture::None => "NONE",
    }
}

fn pm(m: &MeanStd) -> String {
    format!("{:.3} ± {:.3}", m.mean, m.std)
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "n/a".to_string(), |x| format!("{x:.digits$}"))
}
