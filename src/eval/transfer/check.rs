//! The held-out families check: a bundle's figures on synthetic families it was not trained on, in
//! seconds. `diverlink train` prints it beside the in-family test accuracy and `diverlink eval` puts it
//! in its report, so that a user sees how much of a figure measured on the training data's own
//! divers, cameras and noise to expect elsewhere.

use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::{AXES, TestSet, TransferOptions, axis_splits, differs, evaluate_set};
use crate::config::Config;
use crate::eval::EvalError;
use crate::progress::Progress;
use crate::recognisers::{Bundle, ModelKind};
use crate::synth::activity::ActivityFamily;
use crate::synth::{self, Families};

/// What the check measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FamilyCheck {
    /// Spec of the held-out families (`synth::Families::parse` reads it).
    pub families: String,
    pub data_seed: u64,
    pub clips: usize,
    pub recordings: usize,
    /// Clip accuracy per model (`fused`, `sttr`, `mlp`).
    pub fused: f64,
    pub sttr: f64,
    pub mlp: f64,
    /// Signs in the recordings, and how many of them were commanded.
    pub events: usize,
    pub detected: usize,
    pub false_commands_per_10min_idle: Option<f64>,
    /// The same without the false STOPs (they halt the vehicle).
    #[serde(default)]
    pub false_non_stop_per_10min_idle: Option<f64>,
    /// The families the training data shares with the check (from the data's `families.json`);
    /// `None` when the data does not say (not made by `diverlink synth`).
    pub shared_with_training: Option<Vec<String>>,
    pub seconds: f64,
}

/// The check's families and size: everything the shipped bundle was not trained on (performance
/// family b, the near and above cameras, the flicker and silt noise models, all non-command activity).
pub fn options() -> TransferOptions {
    TransferOptions {
        train: Families {
            activities: Vec::new(),
            ..Families::train()
        },
        holdout: Families {
            activities: ActivityFamily::ALL.to_vec(),
            ..Families::holdout()
        },
        test_clips_per_class: 8,
        test_divers: 4,
        test_streams: 4,
        per_axis: false,
        ..TransferOptions::default()
    }
}

/// Run the check on `bundle` with `config`; `trained_on`: the families of the training data when it is
/// known (synthetic data), so that the report says which of the check's families it had seen.
pub fn run(
    bundle: &Bundle,
    config: &Config,
    seed: u64,
    trained_on: Option<&Families>,
) -> Result<FamilyCheck, EvalError> {
    let started = Instant::now();
    let mut t = options();
    let shared = trained_on.map(|f| {
        t.train = f.clone();
        axis_splits(f, &t.holdout)
            .into_iter()
            .filter(|a| !a.overlap.is_empty())
            .map(|a| format!("{} {}", a.axis, a.overlap.join(",")))
            .collect::<Vec<_>>()
    });
    let set = TestSet {
        name: "held-out families".into(),
        families: t.holdout.clone(),
        held_out_axes: AXES
            .into_iter()
            .filter(|a| differs(&t.train, &t.holdout, a))
            .collect(),
    };
    let r = evaluate_set(seed, &Progress::silent(), &t, &set, bundle, config)?;
    let acc = |m: &str| r.models.get(m).map(|m| m.accuracy.mean).unwrap_or(f64::NAN);
    let (events, detected) = r
        .streams
        .as_ref()
        .map(|s| (s.events, s.detected))
        .unwrap_or((0, 0));
    Ok(FamilyCheck {
        families: r.families.clone(),
        data_seed: r.data_seed,
        clips: r.clips,
        recordings: t.test_streams,
        fused: acc("fused"),
        sttr: acc("sttr"),
        mlp: acc("mlp"),
        events,
        detected,
        false_commands_per_10min_idle: r.false_commands_per_10min_idle,
        false_non_stop_per_10min_idle: r.false_non_stop_per_10min_idle,
        shared_with_training: shared,
        seconds: started.elapsed().as_secs_f64(),
    })
}

/// [`run`] when the bundle has both recognisers (the engine needs them), with the training families
/// read from the `families.json` of the data it was trained from (`trained_from`), when there is one.
/// `None` without both recognisers.
pub fn maybe_run(
    bundle: &Bundle,
    config: &Config,
    seed: u64,
    trained_from: Option<&std::path::Path>,
) -> Result<Option<FamilyCheck>, EvalError> {
    if !(bundle.has(ModelKind::Sttr) && bundle.has(ModelKind::Mlp)) {
        return Ok(None);
    }
    let trained_on = trained_from.and_then(generated_families);
    run(bundle, config, seed, trained_on.as_ref()).map(Some)
}

/// The families a `diverlink synth` data root was drawn from: `families.json` beside its `holistic/`
/// or `hands/` folder. `None` when there is none or it cannot be read (data from elsewhere).
pub fn generated_families(data: &std::path::Path) -> Option<Families> {
    let candidates = [
        data.join(synth::FAMILIES_FILE),
        data.parent()?.join(synth::FAMILIES_FILE),
    ];
    let text = candidates.iter().find_map(|p| std::fs::read_to_string(p).ok())?;
    let value: serde_json::Value = serde_json::from_str(&text).ok()?;
    Families::parse(value.get("families")?.as_str()?).ok()
}

impl FamilyCheck {
    /// The check as a few lines of text, for a terminal or a report.
    pub fn lines(&self) -> Vec<String> {
        let streams = match self.false_commands_per_10min_idle {
            Some(f) => format!(
                "; {} of {} signs commanded, {f:.1} false commands per 10 idle min ({} not STOP)",
                self.detected,
                self.events,
                self.false_non_stop_per_10min_idle
                    .map_or_else(|| "-".to_string(), |n| format!("{n:.1}"))
            ),
            None => String::new(),
        };
        let provenance = match &self.shared_with_training {
            Some(shared) if !shared.is_empty() => format!(
                "not all held out: the training data came from the same generator with {}",
                shared.join("; ")
            ),
            Some(_) => "none of these families is in the training data (its families.json)".to_string(),
            None => "all of it synthetic, and real divers differ from both; `diverlink eval --protocol \
                     transfer` measures more (docs/evaluation.md)"
                .to_string(),
        };
        vec![
            format!(
                "synthetic held-out families ({}; {} clips, {} recordings, data seed {}, {:.0} s):",
                self.families, self.clips, self.recordings, self.data_seed, self.seconds
            ),
            format!(
                "  fused {:.3}, ST-TR {:.3}, MLP {:.3}{streams}",
                self.fused, self.sttr, self.mlp
            ),
            format!("  {provenance}"),
        ]
    }
}
