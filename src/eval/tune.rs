//! Fitting an engine config to a bundle on validation data: temperatures (NLL), fusion weights (clip
//! macro F1) and decision thresholds (stream events detected, under a cap on false idle commands).
//!
//! The recognisers run once per clip and once per recording; every candidate config is then scored by
//! replaying their recorded outputs through a [`Decider`] (see [`crate::engine::trace`]).

use super::clips::decide;
use super::metrics::{accuracy, macro_f1};
use super::streams::{Step, StreamMetrics, StreamOptions, score_steps};
use crate::arbiter::fit_temperature;
use crate::config::{ClassPolicy, Config, FusionMethod};
use crate::gesture::{Gesture, Kind};
use crate::sdg11::{Clip, Recording};

use crate::engine::trace::Trace;
use crate::engine::{ClipLogits, Decider, Engine, EngineError};

/// Why tuning could not run.
#[derive(Debug, thiserror::Error)]
pub enum TuneError {
    #[error(transparent)]
    Engine(#[from] EngineError),
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    #[error(
        "the validation split is empty: too few clips per class for the held-out and validation shares; \
         give more clips (e.g. `diverlink synth --clips-per-class 8`) or a larger --val-frac"
    )]
    NoValidationClips,
}

/// What to optimise under.
#[derive(Debug, Clone)]
pub struct TuneOptions {
    /// Most false idle commands allowed per 10 minutes of idle time in the validation recordings.
    pub max_false_per_10min: f64,
    pub stream: StreamOptions,
}

impl Default for TuneOptions {
    fn default() -> Self {
        TuneOptions {
            max_false_per_10min: 1.0,
            stream: StreamOptions::default(),
        }
    }
}

/// Clip-level figures of one fusion method on the validation clips.
#[derive(Debug, Clone, PartialEq)]
pub struct ClipFigures {
    pub method: FusionMethod,
    pub accuracy: f64,
    pub macro_f1: f64,
    pub static_accuracy: f64,
    pub dynamic_accuracy: f64,
}

/// The tuned config and what it scored on the validation data.
#[derive(Debug, Clone)]
pub struct TuneOutcome {
    pub config: Config,
    pub temperatures: (f32, f32),
    /// Every method with the tuned temperatures (and the tuned weights for `kind_aware`).
    pub clips: Vec<ClipFigures>,
    pub streams: StreamMetrics,
    /// Whether the false-command cap was met (if not, the safest thresholds tried were kept).
    pub cap_met: bool,
    pub candidates_tried: usize,
}

fn grid4(a: &[usize], b: &[f32], c: &[f32], d: &[u32]) -> Vec<(usize, f32, f32, u32)> {
    let mut out = Vec::new();
    for &w in a {
        for &x in b {
            for &y in c {
                for &z in d {
                    out.push((w, x, y, z));
                }
            }
        }
    }
    out
}

fn figures(method: FusionMethod, truth: &[Gesture], pred: &[Gesture]) -> ClipFigures {
    let group = |k: Kind| {
        let (t, p): (Vec<Gesture>, Vec<Gesture>) = truth
            .iter()
            .zip(pred)
            .filter(|(t, _)| t.default_kind() == k)
            .map(|(t, p)| (*t, *p))
            .unzip();
        if t.is_empty() { 0.0 } else { accuracy(&t, &p) }
    };
    ClipFigures {
        method,
        accuracy: accuracy(truth, pred),
        macro_f1: macro_f1(truth, pred),
        static_accuracy: group(Kind::Static),
        dynamic_accuracy: group(Kind::Dynamic),
    }
}

fn clip_predictions(decider: &mut Decider, logits: &[ClipLogits]) -> Vec<Gesture> {
    logits
        .iter()
        .map(|l| decide(&decider.clip_scores(l).fused))
        .collect()
}

fn false_per_10min(m: &StreamMetrics) -> f64 {
    if m.idle_s <= 0.0 {
        0.0
    } else {
        m.false_idle_commands as f64 / m.idle_s * 600.0
    }
}

fn score_traces(
    decider: &mut Decider,
    traces: &[(&Recording, Trace)],
    mlp_classes: usize,
    opts: &StreamOptions,
) -> StreamMetrics {
    let mut total = StreamMetrics::default();
    for (rec, trace) in traces {
        let steps: Vec<Step> = trace
            .replay(decider, mlp_classes)
            .iter()
            .map(Step::from)
            .collect();
        total.merge(&score_steps(rec, &steps, opts));
    }
    total
}

/// Tune `base` for `engine`'s bundle on validation clips and recordings (never the test split: the
/// caller chooses what to pass). `progress` is called with a short message per stage.
pub fn tune(
    engine: &mut Engine,
    base: &Config,
    clips: &[&Clip],
    recordings: &[&Recording],
    opts: &TuneOptions,
    mut progress: impl FnMut(&str),
) -> Result<TuneOutcome, TuneError> {
    // Every figure below would be fitted on nothing and the config written as if tuned.
    if clips.is_empty() {
        return Err(TuneError::NoValidationClips);
    }
    let (sttr_k, mlp_k) = engine.class_counts();
    let mut record_cfg = base.clone();
    record_cfg.fusion.method = FusionMethod::KindAware;
    engine.set_config(record_cfg)?;

    progress("running the recognisers on the validation clips");
    let logits: Vec<ClipLogits> = clips
        .iter()
        .map(|c| engine.clip_logits(&c.frames))
        .collect::<Result<_, _>>()?;
    let truth: Vec<Gesture> = clips.iter().map(|c| c.label).collect();

    progress("fitting temperatures");
    let (mut s_logits, mut s_labels) = (Vec::new(), Vec::new());
    let (mut m_logits, mut m_labels) = (Vec::new(), Vec::new());
    for (l, c) in logits.iter().zip(clips) {
        if let Some(s) = &l.sttr
            && c.label.index() < sttr_k
        {
            s_logits.extend_from_slice(s);
            s_labels.push(c.label.index());
        }
        for row in l.mlp.chunks_exact(mlp_k) {
            m_logits.extend_from_slice(row);
            m_labels.push(c.label.index());
        }
    }
    let temps = (
        fit_temperature(&s_logits, sttr_k, &s_labels),
        fit_temperature(&m_logits, mlp_k, &m_labels),
    );
    let mut cfg = base.clone();
    cfg.calibration.sttr_temperature = Some(temps.0);
    cfg.calibration.mlp_temperature = Some(temps.1);

    progress("searching fusion weights");
    let mut tried = 0;
    let mut best = (f64::NEG_INFINITY, cfg.clone());
    for a_static in [0.0f32, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6] {
        for a_dynamic in [0.0f32, 0.2, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0] {
            for gamma in [0.0f32, 1.0, 2.0] {
                for beta in [0.0f32, 1.0] {
                    let mut c = cfg.clone();
                    c.fusion.method = FusionMethod::KindAware;
                    c.fusion.sttr_weight_static = a_static;
                    c.fusion.sttr_weight_dynamic = a_dynamic;
                    c.fusion.confidence_power = gamma;
                    c.fusion.coverage_power = beta;
                    let mut d = engine.decider_for(&c)?;
                    let pred = clip_predictions(&mut d, &logits);
                    tried += 1;
                    // Ties go to the first (smaller weights, simpler settings) candidate.
                    let f1 = macro_f1(&truth, &pred) + 1e-3 * accuracy(&truth, &pred);
                    if f1 > best.0 + 1e-12 {
                        best = (f1, c);
                    }
                }
            }
        }
    }
    cfg = best.1;

    let mut clip_figs = Vec::new();
    for method in FusionMethod::ALL {
        let mut c = cfg.clone();
        c.fusion.method = method;
        let mut d = engine.decider_for(&c)?;
        clip_figs.push(figures(method, &truth, &clip_predictions(&mut d, &logits)));
    }

    progress("recording the validation streams");
    let fps = crate::sdg11::STREAM_FPS;
    let traces: Vec<(&Recording, Trace)> = recordings
        .iter()
        .map(|r| {
            let f = if r.fps.is_finite() && r.fps > 0.0 {
                r.fps
            } else {
                fps
            };
            engine.trace(&r.frames, f).map(|t| (*r, t))
        })
        .collect::<Result<_, _>>()?;

    progress("searching decision thresholds");
    let stop = Gesture::Stop.name().to_string();
    // (cap met, detected - wrong, -false, candidate): lexicographic, so the cap comes first.
    let mut best: Option<((bool, i64, i64), Config, StreamMetrics)> = None;
    for (span, enter, margin, hold) in grid4(
        &[5, 10, 20, 30],
        &[0.3, 0.4, 0.5, 0.6, 0.7, 0.8],
        &[0.05, 0.15, 0.3],
        &[1, 2, 4, 8],
    ) {
        let mut c = cfg.clone();
        c.fusion.mlp_span = span;
        c.fusion.mlp_min_usable = c.fusion.mlp_min_usable.min(span);
        c.policy.default = ClassPolicy {
            enter,
            exit: enter * 0.6,
            margin,
            hold,
            ..c.policy.default
        };
        // STOP keeps its faster settings relative to the rest.
        let patch = c.policy.class.entry(stop.clone()).or_default();
        patch.enter = Some((enter - 0.1).max(0.3));
        patch.exit = Some(((enter - 0.1).max(0.3)) * 0.6);
        patch.hold = Some((hold / 2).max(1));
        if c.validate().is_err() {
            continue;
        }
        let mut d = engine.decider_for(&c)?;
        let m = score_traces(&mut d, &traces, mlp_k, &opts.stream);
        tried += 1;
        let key = (
            false_per_10min(&m) <= opts.max_false_per_10min,
            m.detected as i64 - m.wrong_commands as i64,
            -(m.false_idle_commands as i64),
        );
        if best.as_ref().is_none_or(|(k, ..)| key > *k) {
            best = Some((key, c, m));
        }
    }
    let (cap_met, cfg, streams) = match best {
        Some((k, c, m)) => (k.0, c, m),
        None => (true, cfg, StreamMetrics::default()),
    };
    engine.set_config(base.clone())?;
    Ok(TuneOutcome {
        config: cfg,
        temperatures: temps,
        clips: clip_figs,
        streams,
        cap_met,
        candidates_tried: tried,
    })
}
