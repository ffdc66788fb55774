//! Fitting an engine config to a bundle on validation data: temperatures (NLL), fusion weights (clip
//! macro F1) and decision thresholds (stream events detected, under a cap on false idle commands).
//!
//! The recognisers run once per clip and once per recording; every candidate config is then scored by
//! replaying their recorded outputs through a [`Decider`] (see [`crate::engine::trace`]).

use super::clips::decide;
use super::metrics::{accuracy, macro_f1};
use super::streams::{Step, StreamMetrics, StreamOptions, score_steps};
use crate::arbiter::fit_temperature;
use crate::config::{ChainError, ClassPolicy, Config, FusionMethod, check_chain};
use crate::fsm::MissionConfig;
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
    #[error("no tuned config can agree with the mission config: {0}")]
    Chain(#[from] ChainError),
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
    /// Longest median onset-to-command latency allowed on the validation recordings, seconds.
    pub max_median_latency_s: f64,
    pub stream: StreamOptions,
    /// The mission the tuned engine will run with: every candidate must agree with it on STOP
    /// (`check_chain`), so STOP's `enter` never goes below its `stop.min_confidence`. The other
    /// gestures' `enter` needs no floor: the mission acts on the engine's fires of them as they are.
    pub mission: MissionConfig,
}

impl Default for TuneOptions {
    fn default() -> Self {
        TuneOptions {
            max_false_per_10min: 1.0,
            max_median_latency_s: 1.0,
            stream: StreamOptions::default(),
            mission: MissionConfig::default(),
        }
    }
}

/// How far a fusion setting is from an even split of the say between the models: among settings whose
/// validation macro F1 is within one clip of the best, the most even wins. Weights at the ends of the
/// grid (all of the say to one model) are what a small validation set rewards by chance and what
/// failed to carry over to new divers (docs/arbiter.md), so the search leans towards the middle.
fn imbalance(a_static: f32, a_dynamic: f32, gamma: f32) -> f32 {
    (a_static - 0.5).abs() + (a_dynamic - 0.5).abs() + 0.01 * gamma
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
    /// Whether the median latency stayed under [`TuneOptions::max_median_latency_s`].
    pub latency_met: bool,
    pub candidates_tried: usize,
}

/// How a threshold candidate ranks: (false-command cap met, latency cap met, detected - wrong, -false).
type ThresholdKey = (bool, bool, i64, i64);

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

/// The decision-threshold grid over `cfg`: `mlp_span`, `enter` (exit at 0.6 of it), `margin`, `hold`.
/// STOP keeps its faster settings relative to the rest: `enter` 0.1 lower and half the hold, but never
/// below `stop_floor`, the mission's `stop.min_confidence`, so that every STOP the tuned engine fires is one
/// the mission acts on (`check_chain`).
fn threshold_candidates(cfg: &Config, stop_floor: f32) -> Vec<Config> {
    // The base's own spelling of STOP (an alias such as `stop`), else its name: a second key for the
    // class would be rejected.
    let stop = (cfg.policy.class.keys())
        .find(|name| Gesture::parse_name(name) == Some(Gesture::Stop))
        .cloned()
        .unwrap_or_else(|| Gesture::Stop.name().to_string());
    let mut out = Vec::new();
    for (span, enter, margin, hold) in grid4(
        &[5, 10, 20, 30],
        &[0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9],
        &[0.05, 0.15, 0.3],
        &[1, 2, 4, 8, 12],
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
        let stop_enter = (enter - 0.1).max(0.3).max(stop_floor);
        let patch = c.policy.class.entry(stop.clone()).or_default();
        patch.enter = Some(stop_enter);
        patch.exit = Some(stop_enter * 0.6);
        patch.hold = Some((hold / 2).max(1));
        out.push(c);
    }
    out
}

/// Replays every recording through a fresh decider for `config`: each recording starts its clock at 0,
/// and a decider carried over would still hold the previous recording's refractory clocks (a
/// `Decider::reset` keeps them on purpose, for drop-outs within one stream), blocking gestures.
fn score_traces(
    engine: &Engine,
    config: &Config,
    traces: &[(&Recording, Trace)],
    mlp_classes: usize,
    opts: &StreamOptions,
) -> Result<StreamMetrics, TuneError> {
    let mut total = StreamMetrics::default();
    for (rec, trace) in traces {
        let mut decider = engine.decider_for(config)?;
        let steps: Vec<Step> = trace
            .replay(&mut decider, mlp_classes)
            .iter()
            .map(Step::from)
            .collect();
        total.merge(&score_steps(rec, &steps, opts));
    }
    Ok(total)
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
    let mut scored: Vec<(f64, f32, Config)> = Vec::new();
    for a_static in [0.0f32, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8] {
        for a_dynamic in [0.2f32, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0] {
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
                    let f1 = macro_f1(&truth, &pred) + 1e-3 * accuracy(&truth, &pred);
                    scored.push((f1, imbalance(a_static, a_dynamic, gamma), c));
                }
            }
        }
    }
    let top = scored.iter().map(|s| s.0).fold(f64::NEG_INFINITY, f64::max);
    // One clip's worth of macro F1 (roughly 1 / clips): differences below it are noise.
    let tolerance = 1.0 / truth.len() as f64;
    // Ties (same evenness) go to the first: smaller weights, simpler settings.
    let mut chosen: Option<&(f64, f32, Config)> = None;
    for s in scored.iter().filter(|s| s.0 >= top - tolerance) {
        if chosen.is_none_or(|c| s.1 < c.1 - 1e-6) {
            chosen = Some(s);
        }
    }
    if let Some(c) = chosen {
        cfg = c.2.clone();
    }

    let mut clip_figs = Vec::new();
    for method in FusionMethod::ALL {
        let mut c = cfg.clone();
        c.fusion.method = method;
        let mut d = engine.decider_for(&c)?;
        clip_figs.push(figures(method, &truth, &clip_predictions(&mut d, &logits)));
    }

    progress("recording the validation streams");
    let traces: Vec<(&Recording, Trace)> = recordings
        .iter()
        .map(|r| engine.trace(&r.frames, r.frame_rate()).map(|t| (*r, t)))
        .collect::<Result<_, _>>()?;

    progress("searching decision thresholds");
    // (cap met, latency met, detected - wrong, -false): lexicographic, so the caps come first.
    let mut best: Option<(ThresholdKey, Config, StreamMetrics)> = None;
    for c in threshold_candidates(&cfg, opts.mission.stop.min_confidence) {
        if c.validate().is_err() || check_chain(&c, &opts.mission).is_err() {
            continue;
        }
        let m = score_traces(engine, &c, &traces, mlp_k, &opts.stream)?;
        tried += 1;
        let key = (
            false_per_10min(&m) <= opts.max_false_per_10min,
            m.median_latency_s()
                .is_some_and(|l| l < opts.max_median_latency_s),
            m.detected as i64 - m.wrong_commands as i64,
            -(m.false_idle_commands as i64),
        );
        if best.as_ref().is_none_or(|(k, ..)| key > *k) {
            best = Some((key, c, m));
        }
    }
    let (cap_met, latency_met, cfg, streams) = match best {
        Some((k, c, m)) => (k.0, k.1, c, m),
        None => (true, false, cfg, StreamMetrics::default()),
    };
    engine.set_config(base.clone())?;
    // Every candidate agrees; this catches a mission no candidate can agree with (the base is kept then).
    check_chain(&cfg, &opts.mission)?;
    Ok(TuneOutcome {
        config: cfg,
        temperatures: temps,
        clips: clip_figs,
        streams,
        cap_met,
        latency_met,
        candidates_tried: tried,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const STOP: usize = Gesture::Stop as usize;

    #[test]
    fn threshold_candidates_keep_stop_at_or_above_the_missions_threshold() {
        for floor in [MissionConfig::default().stop.min_confidence, 0.65] {
            let mut mission = MissionConfig::default();
            mission.stop.min_confidence = floor;
            let all = threshold_candidates(&Config::default(), floor);
            assert_eq!(all.len(), 4 * 7 * 3 * 5);
            for c in &all {
                let stop = c.resolve().unwrap().policy[STOP];
                assert!(stop.enter >= floor, "STOP enter {} below {floor}", stop.enter);
                check_chain(c, &mission).unwrap();
            }
        }
        // Where the mission allows it, STOP stays 0.1 under the rest.
        let c = threshold_candidates(&Config::default(), 0.5)
            .into_iter()
            .find(|c| c.policy.default.enter == 0.7)
            .unwrap();
        assert!((c.resolve().unwrap().policy[STOP].enter - 0.6).abs() < 1e-6);
    }

    #[test]
    fn every_threshold_candidate_fires_a_gesture_as_exactly_one_mission_command() {
        // Tune scores a candidate by its engine fires, so each fire must be one mission command: for
        // every `enter` on the grid, below the mission's decisions.min_confidence too, a showing that
        // dips between exit and enter and rises again is commanded once.
        let mission = MissionConfig::default();
        let all = threshold_candidates(&Config::default(), mission.stop.min_confidence);
        let mut enters: Vec<f32> = all.iter().map(|c| c.policy.default.enter).collect();
        enters.sort_by(f32::total_cmp);
        enters.dedup();
        assert!(
            enters.iter().any(|&e| e < mission.decisions.min_confidence),
            "{enters:?}"
        );
        for enter in enters {
            let c = all
                .iter()
                .find(|c| c.policy.default.enter == enter && c.policy.default.hold == 4)
                .unwrap();
            check_chain(c, &mission).unwrap();
            assert_eq!(
                crate::config::chain::tests::fires_and_commands(c),
                (1, 1),
                "enter {enter}"
            );
        }
    }

    #[test]
    fn threshold_candidates_keep_the_bases_spelling_of_stop() {
        let base = Config::from_toml_str("[policy.class.stop]\nhold = 3\n").unwrap();
        for c in threshold_candidates(&base, 0.5) {
            c.validate().unwrap();
            assert_eq!(c.policy.class.len(), 1);
        }
    }
}
