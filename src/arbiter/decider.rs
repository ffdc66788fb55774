//! The arbiter assembled: calibration, MLP pooling, fusion, the joint gate and the policy, one step at a
//! time. It sees only logits (and what the engine measured of the window), so tuning can replay recorded
//! model outputs through it under many configs; the engine only windows the frames and schedules the
//! recognisers.

use std::ops::Range;

use serde::Serialize;

use super::history::LogitRing;
use super::{Evidence, Fuser, Gate, Joint, Policy, Stillness, softmax_into, top2};
use crate::config::{Config, FusionMethod, Pool, Resolved};
use crate::gesture::Gesture;
use crate::keypoints::Coverage;

/// One decision step: what the arbiter decided from the recognisers' outputs, and on what.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Decision {
    /// The active gesture; `Gesture::None` = no gesture.
    pub gesture: Gesture,
    /// Fused probability of `gesture` (for `None`: one minus the top gesture's fused probability).
    pub confidence: f32,
    /// Timestamp (s) of the newest frame, or of the tick for a stall.
    pub t: f64,
    /// The ST-TR's top class and calibrated probability (`(None, 0)` when it did not run).
    pub sttr: (Gesture, f32),
    /// The MLP's top pooled class and probability (`(None, 0)` when too few frames had a hand).
    pub mlp: (Gesture, f32),
    /// The (ST-TR, MLP) weights used for the decided class (the fused top class when `None`).
    pub weights: (f32, f32),
    /// Detection coverage of the frames in the window.
    pub coverage: Coverage,
    /// Engine frame numbers (accepted frames, from 0) the window holds.
    pub frames: Range<u64>,
    /// True on the step a command fires.
    pub fired: bool,
    /// True when the stream has stalled: no decision can be made, the mission must fail safe.
    pub stalled: bool,
    /// The fused top gesture when the joint rule held it back (docs/arbiter.md, "Joint rejection").
    pub held_back: Option<Gesture>,
    /// The rule `held_back` failed (`sttr`, `motion`, `mlp`, `veto`, `turn`, `hold`, `place`, `shape`;
    /// `arbiter::gate`).
    pub held_by: Option<&'static str>,
    /// Body-centred wrist motion over the window (body lengths, `engine::motion`).
    pub motion: f32,
    /// Hold motion of the raised hand over the last third of a second (body lengths, `engine::hold`;
    /// `None`: no hand in enough recent frames).
    pub hand_motion: Option<f32>,
    /// The window's turn (`engine::hold`): how much the body's facing ratio varied, 1 = not at all.
    pub turn: f32,
    /// The raised hand's index fingertip in the body frame (body lengths from the shoulder midpoint,
    /// y down; `engine::hold`); `None`: no hand in enough recent frames.
    pub tip: Option<[f32; 2]>,
    /// How far the raised hand's index fingertip reaches from the wrist, in knuckle distances
    /// (`engine::hold`); `None`: no hand in enough recent frames.
    pub index_reach: Option<f32>,
    /// The highest either hand's index fingertip came over the last third of a second (body lengths
    /// below the shoulder line, `engine::hold`); `None`: not both hands in enough recent frames.
    pub highest_tip: Option<f32>,
}

/// Per-clip probabilities over `Gesture::ALL` (11-class models give `None` zero).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ClipScores {
    pub sttr: Vec<f32>,
    pub mlp: Vec<f32>,
    pub fused: Vec<f32>,
}

/// A clip's raw model outputs (see `Engine::clip_logits`).
#[derive(Debug, Clone, PartialEq)]
pub struct ClipLogits {
    pub sttr: Option<Vec<f32>>,
    /// Row-major, one row per frame with a hand.
    pub mlp: Vec<f32>,
    pub sttr_coverage: f32,
    pub mlp_coverage: f32,
}

/// Calibrated, pooled, fused and decided: the state behind every decision step.
#[derive(Debug, Clone)]
pub struct Decider {
    config: Config,
    temps: (f32, f32),
    bundle_temps: (f32, f32),
    sttr_classes: usize,
    mlp_classes: usize,
    fuser: Fuser,
    gate: Gate,
    policy: Policy,
    mlp: LogitRing,
}

/// What one decision step rests on besides the logits.
#[derive(Debug, Clone)]
pub struct StepInput<'a> {
    pub sttr_logits: Option<&'a [f32]>,
    /// Share of the window with any keypoints.
    pub sttr_coverage: f32,
    /// Frames the window holds (received since the start or the last reset; the rest is padding).
    pub filled: usize,
    /// Frames of the window with any keypoints (not padding, not detection gaps).
    pub real_frames: usize,
    /// Body-centred wrist motion over the window (`engine::motion`, body lengths).
    pub motion: f32,
    /// The raised hand's hold motion and the window's turn (`engine::hold`).
    pub stillness: Stillness,
    pub coverage: Coverage,
    pub frames: Range<u64>,
    pub t: f64,
}

fn top(p: &[f32; Gesture::COUNT]) -> (Gesture, f32) {
    let (i, p1, _) = top2(p);
    (Gesture::ALL[i], p1)
}

impl Decider {
    /// `bundle_temps`: the (ST-TR, MLP) temperatures fitted into the bundle, used where the config leaves
    /// them out. `config` must have been validated.
    pub fn new(
        config: &Config,
        resolved: &Resolved,
        bundle_temps: (f32, f32),
        sttr_classes: usize,
        mlp_classes: usize,
    ) -> Decider {
        let c = &config.calibration;
        Decider {
            config: config.clone(),
            temps: (
                c.sttr_temperature.unwrap_or(bundle_temps.0),
                c.mlp_temperature.unwrap_or(bundle_temps.1),
            ),
            bundle_temps,
            sttr_classes,
            mlp_classes,
            fuser: Fuser::new(&config.fusion, &resolved.kinds),
            gate: Gate::new(&config.gate, resolved),
            policy: Policy::new(resolved),
            mlp: LogitRing::new(config.fusion.mlp_span, mlp_classes),
        }
    }

    /// Swap the config, keeping the MLP history and the policy's state.
    pub fn set_config(&mut self, config: &Config, resolved: &Resolved) {
        let c = &config.calibration;
        self.temps = (
            c.sttr_temperature.unwrap_or(self.bundle_temps.0),
            c.mlp_temperature.unwrap_or(self.bundle_temps.1),
        );
        self.fuser = Fuser::new(&config.fusion, &resolved.kinds);
        self.gate = Gate::new(&config.gate, resolved);
        self.policy.set_table(resolved);
        if config.fusion.mlp_span != self.mlp.capacity() {
            self.mlp = self.mlp.resized(config.fusion.mlp_span);
        }
        self.config = config.clone();
    }

    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The temperatures in use (ST-TR, MLP).
    pub fn temperatures(&self) -> (f32, f32) {
        self.temps
    }

    /// Whether the method needs the model's output at all (lets the engine skip the other model).
    pub fn needs_sttr(&self) -> bool {
        self.config.fusion.method != FusionMethod::MlpOnly
    }

    pub fn needs_mlp(&self) -> bool {
        // An 11-class ST-TR cannot say `None` on its own; the MLP supplies it even for `sttr_only`.
        self.config.fusion.method != FusionMethod::SttrOnly || self.sttr_classes < Gesture::COUNT
    }

    /// Record one frame's MLP logits (`None`: no usable hand, or the MLP was skipped).
    pub fn push_mlp(&mut self, logits: Option<&[f32]>) {
        self.mlp.push(logits);
    }

    /// Forget the MLP history and release the active gesture (a reset window or a stall).
    pub fn reset(&mut self) {
        self.mlp.clear();
        self.policy.release();
    }

    /// Calibrated ST-TR distribution over `Gesture::ALL`.
    pub fn sttr_probs(&self, logits: &[f32]) -> [f32; Gesture::COUNT] {
        let mut p = [0.0; Gesture::COUNT];
        softmax_into(logits, self.temps.0, &mut p[..logits.len()]);
        p
    }

    /// Pool calibrated MLP distributions; `None` when fewer than `mlp_min_usable` frames are given.
    /// Returns the pooled distribution and the number of frames pooled.
    pub fn pool_mlp<'a>(
        &self,
        frames: impl Iterator<Item = &'a [f32]>,
    ) -> Option<([f32; Gesture::COUNT], usize)> {
        let mut acc = [0.0f32; Gesture::COUNT];
        let mut p = [0.0f32; Gesture::COUNT];
        let mut n = 0usize;
        let k = self.mlp_classes;
        for logits in frames {
            softmax_into(logits, self.temps.1, &mut p[..k]);
            match self.config.fusion.mlp_pool {
                Pool::Mean => acc[..k].iter_mut().zip(&p[..k]).for_each(|(a, v)| *a += v),
                Pool::LogMean => acc[..k]
                    .iter_mut()
                    .zip(&p[..k])
                    .for_each(|(a, v)| *a += v.max(crate::arbiter::fusion::PROB_FLOOR).ln()),
            }
            n += 1;
        }
        if n < self.config.fusion.mlp_min_usable {
            return None;
        }
        match self.config.fusion.mlp_pool {
            Pool::Mean => acc[..k].iter_mut().for_each(|a| *a /= n as f32),
            Pool::LogMean => {
                let max = acc[..k].iter().copied().fold(f32::NEG_INFINITY, f32::max);
                let mut sum = 0.0;
                for a in &mut acc[..k] {
                    *a = ((*a - max) / n as f32).exp();
                    sum += *a;
                }
                acc[..k].iter_mut().for_each(|a| *a /= sum);
            }
        }
        Some((acc, n))
    }

    /// Fuse precomputed distributions (clip classification, tuning). Returns the fused distribution.
    pub fn fuse(
        &mut self,
        sttr: Option<&[f32; Gesture::COUNT]>,
        sttr_coverage: f32,
        mlp: Option<&[f32; Gesture::COUNT]>,
        mlp_coverage: f32,
    ) -> [f32; Gesture::COUNT] {
        let ev = Evidence {
            sttr,
            sttr_has_none: self.sttr_classes >= Gesture::COUNT,
            sttr_coverage,
            mlp,
            mlp_coverage,
        };
        let mut out = [0.0; Gesture::COUNT];
        self.fuser.fuse(&ev, &mut out);
        out
    }

    /// Whether a window holding `filled` frames, `real_frames` of them with keypoints, is full enough
    /// for the ST-TR to have a say: a window still filling after a start or a reset, or one with long
    /// detection gaps, shows the model empty frames and then a body, which it reads as a movement.
    pub fn sttr_may_speak(&self, filled: usize, real_frames: usize) -> bool {
        let g = &self.config.gate;
        let need = |share: f32| ((share * self.config.window.len as f32).ceil() as usize).max(1);
        filled >= need(g.sttr_min_fill) && real_frames >= need(g.sttr_min_real)
    }

    /// One decision step over the MLP history and this step's ST-TR logits.
    pub fn step(&mut self, input: &StepInput) -> Decision {
        let span = self.config.fusion.mlp_span;
        let pooled = self.pool_mlp(self.mlp.recent(span));
        let mlp_cov = pooled.as_ref().map_or(0.0, |(_, n)| *n as f32 / span as f32);
        let sttr = input
            .sttr_logits
            .filter(|_| self.sttr_may_speak(input.filled, input.real_frames))
            .map(|l| self.sttr_probs(l));
        let mlp = pooled.map(|(p, _)| p);
        let mut fused = self.fuse(sttr.as_ref(), input.sttr_coverage, mlp.as_ref(), mlp_cov);
        let joint = Joint {
            sttr: sttr.as_ref(),
            mlp: mlp.as_ref(),
            motion: input.motion,
            stillness: input.stillness,
        };
        let held_back = self.gate.apply(&joint, &mut fused);
        let step = self.policy.step(&fused, input.t);
        let shown = if step.gesture == Gesture::None {
            top2(&fused).0
        } else {
            step.gesture.index()
        };
        let w = self.fuser.weights(shown);
        Decision {
            gesture: step.gesture,
            confidence: step.confidence,
            t: input.t,
            sttr: sttr.as_ref().map_or((Gesture::None, 0.0), top),
            mlp: mlp.as_ref().map_or((Gesture::None, 0.0), top),
            weights: (w.sttr, w.mlp),
            coverage: input.coverage,
            frames: input.frames.clone(),
            fired: step.fired,
            stalled: false,
            held_back: held_back.map(|h| h.0),
            held_by: held_back.map(|h| h.1),
            motion: input.motion,
            hand_motion: input.stillness.hand_motion,
            turn: input.stillness.turn,
            tip: input.stillness.tip,
            index_reach: input.stillness.index_reach,
            highest_tip: input.stillness.highest_tip,
        }
    }

    /// The no-decision state of a stalled stream.
    pub fn stalled(&mut self, t: f64, frames: Range<u64>) -> Decision {
        self.reset();
        Decision {
            gesture: Gesture::None,
            confidence: 0.0,
            t,
            sttr: (Gesture::None, 0.0),
            mlp: (Gesture::None, 0.0),
            weights: (0.0, 0.0),
            coverage: Coverage::default(),
            frames,
            fired: false,
            stalled: true,
            held_back: None,
            held_by: None,
            motion: 0.0,
            hand_motion: None,
            turn: 1.0,
            tip: None,
            index_reach: None,
            highest_tip: None,
        }
    }

    /// Scores of one clip from its raw model outputs (the whole clip is the MLP's span).
    pub fn clip_scores(&mut self, c: &ClipLogits) -> ClipScores {
        let sttr = c.sttr.as_deref().map(|l| self.sttr_probs(l));
        let mlp = self
            .pool_mlp(c.mlp.chunks_exact(self.mlp_classes.max(1)))
            .map(|(p, _)| p);
        let fused = self.fuse(sttr.as_ref(), c.sttr_coverage, mlp.as_ref(), c.mlp_coverage);
        ClipScores {
            sttr: sttr.map_or_else(|| vec![0.0; Gesture::COUNT], |p| p.to_vec()),
            mlp: mlp.map_or_else(|| vec![0.0; Gesture::COUNT], |p| p.to_vec()),
            fused: fused.to_vec(),
        }
    }
}
