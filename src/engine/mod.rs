//! The streaming engine: frames -> rolling window -> recognisers -> arbiter -> decisions.
//!
//! ```text
//! push(frame, t) ─┬─ normalise into the 60-frame ring ── every `stride` frames: ST-TR ─┐
//!                 └─ MLP on the frame (when a hand is present) ── logit ring ───────────┴─ Decider ─> Decision
//! ```
//!
//! Buffers are allocated when the engine is built; a frame in steady state allocates nothing in the
//! engine itself (the recognisers' own buffers are theirs).

pub mod bench;
pub mod hold;
mod mirror;
pub mod motion;
pub mod trace;
mod window;

use std::ops::Range;

use serde::Serialize;

use crate::config::{Config, ConfigError, FusionMethod, Resolved};
use crate::gesture::Gesture;
use crate::keypoints::{Frame, Layout, Normaliser, Part, handedness};
use crate::recognisers::{Bundle, FrameClassifier, ModelKind, RecogniserError, SequenceClassifier};

pub use crate::arbiter::{ClipLogits, ClipScores, Decider, Decision, StepInput};
use hold::HoldRing;
use mirror::MirrorView;
use motion::MotionRing;
use window::{FrameRing, Presence};

/// Why the engine could not be built or could not run a step.
#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("the {model} failed: {source}")]
    Recogniser {
        model: ModelKind,
        source: RecogniserError,
    },
    #[error("fusion method `{method}` needs the {model}, which the bundle lacks")]
    MissingModel { method: &'static str, model: ModelKind },
    #[error("the {model} outputs {found} classes; the engine reads 11 (SDG11) or 12 (with NONE)")]
    ClassCount { model: ModelKind, found: usize },
    #[error("the {model} reads the {found} layout, the bundle is {expected}")]
    Layout {
        model: ModelKind,
        found: &'static str,
        expected: &'static str,
    },
    #[error("classify_clip needs at least one frame")]
    EmptyClip,
}

/// What happened to the frames pushed so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct EngineStats {
    pub frames_in: u64,
    pub frames_accepted: u64,
    /// Frames with every part missing (accepted: they are evidence of "no diver").
    pub empty_frames: u64,
    /// Parts holding NaN or infinite values, treated as missing.
    pub non_finite_parts: u64,
    /// Frames dropped because their timestamp was not after the previous frame's.
    pub out_of_order: u64,
    /// Frames dropped because their timestamp was NaN or infinite.
    pub bad_timestamps: u64,
    /// Windows emptied by a gap longer than `stream.reset_after_gap_s`.
    pub gap_resets: u64,
    /// Times the stream was declared stalled.
    pub stalls: u64,
    pub sttr_runs: u64,
    /// Frames the MLP read (each read twice with `fusion.mlp_mirror`).
    pub mlp_runs: u64,
    pub decisions: u64,
    pub fired: u64,
    pub config_reloads: u64,
}

/// The models an engine runs, with their calibration; [`Engine::new`] takes them from a bundle.
pub struct Models {
    pub layout: Layout,
    pub window_len: usize,
    pub sttr: Option<Box<dyn SequenceClassifier>>,
    pub mlp: Option<Box<dyn FrameClassifier>>,
    pub normaliser: Option<Normaliser>,
    /// Fitted (ST-TR, MLP) temperatures; the config may override them.
    pub temperatures: (f32, f32),
}

impl Models {
    pub fn from_bundle(bundle: &Bundle) -> Models {
        Models {
            layout: bundle.layout(),
            window_len: bundle.window_len(),
            sttr: bundle.sttr(),
            mlp: bundle.mlp(),
            normaliser: bundle.normaliser().cloned(),
            temperatures: (
                bundle.temperature(ModelKind::Sttr),
                bundle.temperature(ModelKind::Mlp),
            ),
        }
    }
}

/// The streaming engine. See the module docs.
pub struct Engine {
    models: Models,
    features: usize,
    sttr_classes: usize,
    mlp_classes: usize,
    resolved: Resolved,
    decider: Decider,
    ring: FrameRing,
    motion: MotionRing,
    hold: HoldRing,
    frame_buf: Vec<f32>,
    window_buf: Vec<f32>,
    sttr_logits: Vec<f32>,
    mlp_logits: Vec<f32>,
    mirror: MirrorView,
    last_t: Option<f64>,
    stalled: bool,
    /// Frames since the window was last emptied.
    since_reset: u64,
    next_frame: u64,
    stats: EngineStats,
    recorder: Option<trace::Trace>,
}

fn check_models(models: &Models, method: FusionMethod) -> Result<(), EngineError> {
    let need = |present: bool, model| {
        if present {
            Ok(())
        } else {
            Err(EngineError::MissingModel {
                method: method.name(),
                model,
            })
        }
    };
    match method {
        FusionMethod::SttrOnly => need(models.sttr.is_some(), ModelKind::Sttr),
        FusionMethod::MlpOnly => need(models.mlp.is_some(), ModelKind::Mlp),
        _ => need(models.sttr.is_some(), ModelKind::Sttr).and(need(models.mlp.is_some(), ModelKind::Mlp)),
    }
}

fn check_window(config: &Config, models: &Models) -> Result<(), ConfigError> {
    if config.window.len != models.window_len {
        return Err(ConfigError::invalid(
            "window.len",
            format!(
                "is {}, but the bundle's models read windows of {} frames",
                config.window.len, models.window_len
            ),
        ));
    }
    Ok(())
}

impl Engine {
    /// An engine running a bundle's ST-TR and MLP under `config`.
    pub fn new(bundle: &Bundle, config: Config) -> Result<Engine, EngineError> {
        Self::from_models(Models::from_bundle(bundle), config)
    }

    pub fn from_models(models: Models, config: Config) -> Result<Engine, EngineError> {
        let resolved = config.resolve()?;
        check_window(&config, &models)?;
        check_models(&models, config.fusion.method)?;
        let expected = models.layout.name();
        let classes = |model, n: usize| {
            if n == Gesture::COUNT || n == Gesture::COUNT - 1 {
                Ok(n)
            } else {
                Err(EngineError::ClassCount { model, found: n })
            }
        };
        let mut sttr_classes = Gesture::COUNT;
        if let Some(s) = &models.sttr {
            sttr_classes = classes(ModelKind::Sttr, s.num_classes())?;
            if s.layout() != models.layout {
                return Err(EngineError::Layout {
                    model: ModelKind::Sttr,
                    found: s.layout().name(),
                    expected,
                });
            }
        }
        let mut mlp_classes = Gesture::COUNT;
        if let Some(m) = &models.mlp {
            mlp_classes = classes(ModelKind::Mlp, m.num_classes())?;
            if m.layout() != models.layout {
                return Err(EngineError::Layout {
                    model: ModelKind::Mlp,
                    found: m.layout().name(),
                    expected,
                });
            }
        }
        let features = models.layout.len();
        let decider = Decider::new(&config, &resolved, models.temperatures, sttr_classes, mlp_classes);
        Ok(Engine {
            features,
            sttr_classes,
            mlp_classes,
            resolved,
            decider,
            ring: FrameRing::new(models.window_len, features),
            motion: MotionRing::new(models.window_len),
            hold: HoldRing::new(models.window_len),
            frame_buf: vec![0.0; features],
            window_buf: vec![0.0; models.window_len * features],
            sttr_logits: vec![0.0; sttr_classes],
            mlp_logits: vec![0.0; mlp_classes],
            mirror: MirrorView::new(models.layout, features, mlp_classes),
            last_t: None,
            stalled: false,
            since_reset: 0,
            next_frame: 0,
            stats: EngineStats::default(),
            recorder: None,
            models,
        })
    }

    pub fn config(&self) -> &Config {
        self.decider.config()
    }

    /// The (ST-TR, MLP) temperatures in use.
    pub fn temperatures(&self) -> (f32, f32) {
        self.decider.temperatures()
    }

    pub fn stats(&self) -> EngineStats {
        self.stats
    }

    /// The model layout frames are converted to.
    pub fn layout(&self) -> Layout {
        self.models.layout
    }

    /// Replace the config at run time. The window, the MLP history and the active gesture are kept; an
    /// invalid config is rejected and the old one stays.
    pub fn set_config(&mut self, c: Config) -> Result<(), ConfigError> {
        let resolved = c.resolve()?;
        check_window(&c, &self.models)?;
        check_models(&self.models, c.fusion.method)
            .map_err(|e| ConfigError::invalid("fusion.method", e.to_string()))?;
        self.decider.set_config(&c, &resolved);
        self.resolved = resolved;
        self.stats.config_reloads += 1;
        Ok(())
    }

    /// The MLP's logits for the frame just converted into `frame_buf` (`frame` as received) into
    /// `mlp_logits`, with its mirror look when `fusion.mlp_mirror` is set; false without an MLP.
    fn run_mlp(&mut self, frame: &Frame) -> Result<bool, EngineError> {
        let Some(mlp) = &mut self.models.mlp else {
            return Ok(false);
        };
        let mirror = self.decider.config().fusion.mlp_mirror;
        let (layout, normaliser) = (self.models.layout, self.models.normaliser.as_ref());
        mlp.logits_into(&self.frame_buf, &mut self.mlp_logits)
            .and_then(|()| {
                if mirror {
                    let logits = &mut self.mlp_logits;
                    self.mirror.blend(mlp.as_mut(), layout, normaliser, frame, logits)
                } else {
                    Ok(())
                }
            })
            .map_err(|source| EngineError::Recogniser {
                model: ModelKind::Mlp,
                source,
            })?;
        Ok(true)
    }

    /// Normalise `frame` into `out` in the model layout; returns which parts were usable.
    fn convert(
        layout: Layout,
        normaliser: Option<&Normaliser>,
        frame: &Frame,
        out: &mut [f32],
        non_finite: &mut u64,
    ) -> Presence {
        let mut usable = [None; 3];
        for (slot, part) in Part::ALL.iter().enumerate() {
            let (Some(_), Some(src)) = (layout.range(*part), frame.part(*part)) else {
                continue;
            };
            if src.iter().any(|v| !v.is_finite()) {
                *non_finite += 1;
                continue;
            }
            usable[slot] = Some(src);
        }
        match normaliser {
            // The normaliser sees all usable parts at once: in the body frame a hand's wrist is placed
            // relative to the pose's shoulders.
            Some(n) => n.apply_parts_into(usable, out),
            None => {
                out.fill(0.0);
                for (part, src) in Part::ALL.iter().zip(usable) {
                    if let (Some(dst), Some(src)) = (layout.range(*part), src) {
                        out[dst].copy_from_slice(src);
                    }
                }
            }
        }
        usable.map(|u| u.is_some())
    }

    fn frame_span(&self) -> Range<u64> {
        self.next_frame - self.ring.filled() as u64..self.next_frame
    }

    /// Feed one frame taken at `t` seconds. Returns a decision on each step (every `window.stride` frames
    /// once `window.min_frames` have arrived). Bad frames are counted in [`Engine::stats`], never fatal;
    /// only a failing recogniser is an error.
    pub fn push(&mut self, frame: &Frame, t: f64) -> Result<Option<Decision>, EngineError> {
        self.stats.frames_in += 1;
        if !t.is_finite() {
            self.stats.bad_timestamps += 1;
            return Ok(None);
        }
        if let Some(last) = self.last_t {
            if t <= last {
                self.stats.out_of_order += 1;
                return Ok(None);
            }
            let gap = t - last;
            if gap > self.config().stream.reset_after_gap_s {
                self.ring.clear();
                self.motion.clear();
                self.hold.clear();
                self.decider.reset();
                self.since_reset = 0;
                self.stats.gap_resets += 1;
            }
        }
        self.last_t = Some(t);
        self.stalled = false;
        self.stats.frames_accepted += 1;
        let mut renamed = None;
        let frame = by_pose(self.config().stream.hands_by_pose, frame, &mut renamed);

        let layout = self.models.layout;
        let present = Self::convert(
            layout,
            self.models.normaliser.as_ref(),
            frame,
            &mut self.frame_buf,
            &mut self.stats.non_finite_parts,
        );
        if !present.iter().any(|p| *p) {
            self.stats.empty_frames += 1;
        }
        self.ring.next_slot().copy_from_slice(&self.frame_buf);
        self.ring.commit(present);
        // Measured on the frame as received (image coordinates, every part it has), whatever the
        // model layout: the motion rule asks where the wrists are relative to the body.
        self.motion.push(motion::body_wrists(frame));
        self.hold.push(frame);
        self.next_frame += 1;
        self.since_reset += 1;

        let hand = present[1] || present[2];
        let mlp_ran = hand && self.decider.needs_mlp() && self.run_mlp(frame)?;
        if mlp_ran {
            self.stats.mlp_runs += 1;
        }
        self.decider.push_mlp(mlp_ran.then_some(&self.mlp_logits[..]));
        if let Some(r) = &mut self.recorder {
            r.push_frame(mlp_ran.then_some(&self.mlp_logits[..]));
        }

        let w = &self.config().window;
        let (min, stride) = (w.min_frames as u64, w.stride as u64);
        if self.since_reset < min || !(self.since_reset - min).is_multiple_of(stride) {
            return Ok(None);
        }
        let sttr_ran = match &mut self.models.sttr {
            Some(sttr) if self.decider.needs_sttr() => {
                self.ring.copy_into(&mut self.window_buf);
                sttr.logits_into(&self.window_buf, &mut self.sttr_logits)
                    .map_err(|source| EngineError::Recogniser {
                        model: ModelKind::Sttr,
                        source,
                    })?;
                self.stats.sttr_runs += 1;
                true
            }
            _ => false,
        };
        let input = StepInput {
            sttr_logits: sttr_ran.then_some(&self.sttr_logits[..]),
            sttr_coverage: self.ring.any_share(),
            filled: self.ring.filled(),
            real_frames: self.ring.real_frames(),
            motion: self.motion.energy(),
            stillness: self.hold.measure(),
            coverage: self.ring.coverage(),
            frames: self.frame_span(),
            t,
        };
        if let Some(r) = &mut self.recorder {
            r.push_step(&input);
        }
        let d = self.decider.step(&input);
        self.stats.decisions += 1;
        self.stats.fired += d.fired as u64;
        Ok(Some(d))
    }

    /// Stall detection without a frame: `Some` stalled decision on every tick while no frame has arrived
    /// for `stream.stall_after_s` (the window is kept, the active gesture released), `None` otherwise.
    /// Before the first frame, nothing has stalled.
    pub fn tick(&mut self, t: f64) -> Option<Decision> {
        let last = self.last_t?;
        if t.is_nan() || t - last <= self.config().stream.stall_after_s {
            return None;
        }
        if !self.stalled {
            self.stalled = true;
            self.stats.stalls += 1;
        }
        Some(self.decider.stalled(t, self.frame_span()))
    }

    /// Classify one clip without touching the stream state: the ST-TR on the clip's last `window.len`
    /// frames (front-padded when shorter), the MLP pooled over every frame with a hand, and the fusion.
    pub fn classify_clip(&mut self, frames: &[Frame]) -> Result<ClipScores, EngineError> {
        let logits = self.clip_logits(frames)?;
        Ok(self.decider.clip_scores(&logits))
    }

    /// Raw model outputs for one clip, for tuning: (ST-TR logits, per-frame MLP logits of the frames with
    /// a hand, share of window frames with any part, share of frames with a hand).
    pub fn clip_logits(&mut self, frames: &[Frame]) -> Result<ClipLogits, EngineError> {
        if frames.is_empty() {
            return Err(EngineError::EmptyClip);
        }
        let len = self.models.window_len;
        let f = self.features;
        let layout = self.models.layout;
        let tail = &frames[frames.len().saturating_sub(len)..];
        let pad = len - tail.len();
        let mut window = vec![0.0f32; len * f];
        let (mut any, mut usable, mut junk) = (0usize, 0usize, 0u64);
        let mut mlp = Vec::new();
        let on = self.config().stream.hands_by_pose;
        for (i, frame) in frames.iter().enumerate() {
            let mut renamed = None;
            let frame = by_pose(on, frame, &mut renamed);
            let present = Self::convert(
                layout,
                self.models.normaliser.as_ref(),
                frame,
                &mut self.frame_buf,
                &mut junk,
            );
            if i + len >= frames.len() {
                let row = pad + i + tail.len() - frames.len();
                window[row * f..(row + 1) * f].copy_from_slice(&self.frame_buf);
                any += present.iter().any(|p| *p) as usize;
            }
            if (present[1] || present[2]) && self.run_mlp(frame)? {
                mlp.extend_from_slice(&self.mlp_logits);
                usable += 1;
            }
        }
        let sttr = match &mut self.models.sttr {
            Some(s) => {
                s.logits_into(&window, &mut self.sttr_logits)
                    .map_err(|source| EngineError::Recogniser {
                        model: ModelKind::Sttr,
                        source,
                    })?;
                Some(self.sttr_logits.clone())
            }
            None => None,
        };
        Ok(ClipLogits {
            sttr,
            mlp,
            sttr_coverage: any as f32 / len as f32,
            mlp_coverage: usable as f32 / frames.len() as f32,
        })
    }

    /// Stream a gap-free recording at `fps` through a fresh copy of the stream state and keep every model
    /// output (see [`trace::Trace`]) for replay under other configs. The stream state is reset before and
    /// after.
    pub fn trace(&mut self, frames: &[Frame], fps: f64) -> Result<trace::Trace, EngineError> {
        self.reset_stream();
        self.recorder = Some(trace::Trace::default());
        let mut result = Ok(());
        for (i, f) in frames.iter().enumerate() {
            if let Err(e) = self.push(f, i as f64 / fps) {
                result = Err(e);
                break;
            }
        }
        let trace = self.recorder.take().unwrap_or_default();
        self.reset_stream();
        result.map(|_| trace)
    }

    /// Forget the stream: window, MLP history, active gesture, clock. Stats and config stay.
    pub fn reset_stream(&mut self) {
        self.ring.clear();
        self.motion.clear();
        self.hold.clear();
        self.decider.reset();
        self.last_t = None;
        self.stalled = false;
        self.since_reset = 0;
        self.next_frame = 0;
    }

    /// A stand-alone decision stage for this engine's models under `c` (tuning replays).
    pub fn decider_for(&self, c: &Config) -> Result<Decider, ConfigError> {
        let resolved = c.resolve()?;
        Ok(Decider::new(
            c,
            &resolved,
            self.models.temperatures,
            self.sttr_classes,
            self.mlp_classes,
        ))
    }

    /// (ST-TR, MLP) output class counts.
    pub fn class_counts(&self) -> (usize, usize) {
        (self.sttr_classes, self.mlp_classes)
    }
}

/// `frame`, or its copy with the hands given to the sides the pose puts them on (`stream.hands_by_pose`),
/// kept in `slot`: most frames need no copy.
fn by_pose<'a>(on: bool, frame: &'a Frame, slot: &'a mut Option<Frame>) -> &'a Frame {
    if on && let Some(f) = handedness::hands_by_pose(frame) {
        return slot.insert(f);
    }
    frame
}

#[cfg(test)]
mod tests;
