//! Training-time augmentation, as seeded recipes applied to a clip's image-coordinate keypoints before
//! normalisation.
//!
//! - [`Augment::transfer`] (the default of `diverlink train` and `eval`) covers what changes between
//!   cameras and divers: the mirror image (the other hand; LEFT and RIGHT swap labels), the diver seen
//!   from another direction (a turn in depth: a camera above her or beside her, [`turn`]), the view
//!   (camera roll, distance, position in the picture, foreshortening), the diver's build (shoulder
//!   width, arm segments, hand size), tempo and onset, 15 FPS footage, bursty hand drop-out
//!   ([`dropout`]) and detector noise on the scale of each part. See [`geometry`].
//! - [`Augment::paper`] is exactly the paper's recipe (Gaussian jitter sigma 0.01, global scale
//!   0.9..1.1, time warp by 0.9 or 1.1 interpolated back to the clip length); [`Augment::underwater`]
//!   adds bursty hand drop-out and 15 FPS duplication to it.
//!
//! Only detected parts are touched: a missing part stays missing (all zeros, flagged absent) through
//! every step, so jitter never turns a missing hand into a fake detection. Every random draw comes from
//! the generator passed in, and a step that is switched off draws nothing, so a recipe's output is a
//! function of its settings, the clip and the seed.

pub mod dropout;
pub mod geometry;
pub mod negative;
pub mod time;
pub mod turn;

use rand::Rng;
use rand::seq::IndexedRandom;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

pub use self::dropout::HandDropout;
use self::dropout::hand_dropout;
use self::geometry::{BuildRange, ViewRange, mirror_label};
pub use self::time::{Tempo, duplicate_15fps, retime, time_warp};
pub use self::turn::TurnRange;
use crate::gesture::Gesture;
use crate::keypoints::Frame;

/// An augmentation recipe (see the module documentation for the named ones).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Augment {
    /// Standard deviation of the Gaussian noise added to every present value (0 disables).
    pub jitter_sigma: f32,
    /// Range of the global scale factor applied to every present value (`None` disables).
    pub scale_range: Option<(f32, f32)>,
    /// Time-warp factors, one picked uniformly per clip (empty disables). 1.1 stretches the motion
    /// (slower, the clip edges are cut), 0.9 compresses it (faster, the edge frames are held).
    pub time_warp_factors: Vec<f64>,
    /// Probability that a clip is time-warped.
    pub time_warp_prob: f64,
    pub hand_dropout: Option<HandDropout>,
    /// Probability that a clip is turned into 15 FPS footage upsampled to 30 (every odd frame repeats
    /// the even one before it).
    pub duplicate_prob: f64,
    /// Probability that a clip is mirrored (only where its label is known and the mirror image is a sign
    /// of the set: [`geometry::mirror_label`]).
    #[serde(default)]
    pub mirror_prob: f64,
    /// The diver's build, drawn once per clip (`None` disables).
    #[serde(default)]
    pub build: Option<BuildRange>,
    /// The camera's view, drawn once per clip (`None` disables).
    #[serde(default)]
    pub view: Option<ViewRange>,
    /// Tempo and onset, drawn once per clip (`None` disables).
    #[serde(default)]
    pub tempo: Option<Tempo>,
    /// Gaussian noise per frame and landmark with a deviation of this share of its part's size
    /// (shoulder width, palm length; 0 disables).
    #[serde(default)]
    pub relative_jitter: f32,
    /// The diver seen from another direction (a turn in depth), before the view.
    #[serde(default)]
    pub turn: Option<TurnRange>,
}

impl Default for Augment {
    fn default() -> Self {
        Augment::transfer()
    }
}

impl Augment {
    /// The paper: jitter N(0, 0.01), scale U(0.9, 1.1), time warp 0.9 or 1.1 on every clip.
    pub fn paper() -> Self {
        Augment {
            jitter_sigma: 0.01,
            scale_range: Some((0.9, 1.1)),
            time_warp_factors: vec![0.9, 1.1],
            time_warp_prob: 1.0,
            ..Augment::none()
        }
    }

    /// The paper's recipe plus bursty hand drop-out and 15 FPS duplication on a third of the clips.
    pub fn underwater() -> Self {
        Augment {
            hand_dropout: Some(HandDropout {
                start_prob: 0.05,
                mean_burst: 8.0,
            }),
            duplicate_prob: 0.3,
            ..Augment::paper()
        }
    }

    /// What changes between cameras and divers, for models that must work on divers and footage the
    /// data did not show:
    ///
    /// - mirror image on half of the clips (LEFT and RIGHT swap labels);
    /// - build: shoulder width, upper arm, forearm and hand size each 1 +- 12%;
    /// - view: roll +-20 degrees, scale 0.7..1.4 (log-uniform), stretch along the diver's horizontal
    ///   1/1.15..1.15, moved by +-15% of the picture in x and y;
    /// - tempo 0.7..1.4 (log-uniform) and an onset moved by up to 10% of the clip;
    /// - noise of 5% of each part's size per landmark and frame (shoulder width, palm length);
    /// - 15 FPS footage on 30% of the clips; hand drop-out bursts (start 3% per frame, 8 frames long:
    ///   about a fifth of the seen hand frames lost on top of what the detector already lost).
    ///
    /// No fixed absolute jitter or scale: the view and the relative noise cover them in proportion to
    /// the diver's size in the picture.
    pub fn transfer() -> Self {
        Augment {
            mirror_prob: 0.5,
            build: Some(BuildRange { max_change: 0.12 }),
            view: Some(ViewRange {
                max_roll_deg: 20.0,
                scale: (0.7, 1.4),
                max_stretch: 0.15,
                max_shift: 0.15,
            }),
            tempo: Some(Tempo {
                range: (0.7, 1.4),
                max_shift: 0.1,
            }),
            relative_jitter: 0.05,
            duplicate_prob: 0.3,
            hand_dropout: Some(HandDropout {
                start_prob: 0.03,
                mean_burst: 8.0,
            }),
            turn: Some(TurnRange {
                max_pitch_deg: 30.0,
                max_yaw_deg: 20.0,
            }),
            ..Augment::none()
        }
    }

    /// No change at all (for switching augmentation off without special cases).
    pub fn none() -> Self {
        Augment {
            jitter_sigma: 0.0,
            scale_range: None,
            time_warp_factors: Vec::new(),
            time_warp_prob: 0.0,
            hand_dropout: None,
            duplicate_prob: 0.0,
            mirror_prob: 0.0,
            build: None,
            view: None,
            tempo: None,
            relative_jitter: 0.0,
            turn: None,
        }
    }

    /// The recipe for a bundle's training record: the Debug form of the paper's fields, then each of the
    /// later steps only when it is on, so that bundles trained with the paper's or the underwater recipe
    /// record what they always recorded.
    pub fn describe(&self) -> String {
        let mut s = format!(
            "Augment {{ jitter_sigma: {:?}, scale_range: {:?}, time_warp_factors: {:?}, time_warp_prob: {:?}, \
             hand_dropout: {:?}, duplicate_prob: {:?}",
            self.jitter_sigma,
            self.scale_range,
            self.time_warp_factors,
            self.time_warp_prob,
            self.hand_dropout,
            self.duplicate_prob
        );
        if self.mirror_prob > 0.0 {
            s += &format!(", mirror_prob: {:?}", self.mirror_prob);
        }
        if let Some(b) = &self.build {
            s += &format!(", build: {b:?}");
        }
        if let Some(v) = &self.view {
            s += &format!(", view: {v:?}");
        }
        if let Some(t) = &self.tempo {
            s += &format!(", tempo: {t:?}");
        }
        if self.relative_jitter > 0.0 {
            s += &format!(", relative_jitter: {:?}", self.relative_jitter);
        }
        if let Some(t) = &self.turn {
            s += &format!(", turn: {t:?}");
        }
        s + " }"
    }

    /// An augmented copy of a clip whose label is not known: like [`Augment::apply_labelled`] but never
    /// mirrored.
    pub fn apply(&self, frames: &[Frame], rng: &mut impl Rng) -> Vec<Frame> {
        self.run(frames, None, rng).0
    }

    /// An augmented copy of a clip of `label`, same length, and the label it now shows (the mirror
    /// image of LEFT is RIGHT). Steps: mirror, build, turn, view; then the paper's jitter, scale and warp;
    /// tempo, relative noise, 15 FPS duplication and drop-out.
    pub fn apply_labelled(
        &self,
        frames: &[Frame],
        label: Gesture,
        rng: &mut impl Rng,
    ) -> (Vec<Frame>, Gesture) {
        let (out, label) = self.run(frames, Some(label), rng);
        (out, label.expect("a known label stays known"))
    }

    fn run(
        &self,
        frames: &[Frame],
        label: Option<Gesture>,
        rng: &mut impl Rng,
    ) -> (Vec<Frame>, Option<Gesture>) {
        let mut out = frames.to_vec();
        let mut label = label;
        if out.is_empty() {
            return (out, label);
        }
        if self.mirror_prob > 0.0
            && let Some(mirrored) = label.and_then(mirror_label)
            && rng.random_bool(self.mirror_prob.min(1.0))
        {
            out = out.iter().map(Frame::mirrored).collect();
            label = Some(mirrored);
        }
        if let Some(range) = self.build {
            let build = range.sample(rng);
            out.iter_mut().for_each(|f| build.apply(f));
        }
        if let Some(range) = self.turn {
            let turn = range.sample(&out, rng);
            out.iter_mut().for_each(|f| turn.apply(f));
        }
        if let Some(range) = self.view {
            let view = range.sample(&out, rng);
            out.iter_mut().for_each(|f| view.apply(f));
        }
        if self.jitter_sigma > 0.0
            && let Ok(normal) = Normal::new(0.0f32, self.jitter_sigma)
        {
            for f in &mut out {
                map_present(f, |v| v + normal.sample(rng));
            }
        }
        if let Some((lo, hi)) = self.scale_range
            && lo < hi
        {
            let s = rng.random_range(lo..hi);
            for f in &mut out {
                map_present(f, |v| v * s);
            }
        }
        if self.time_warp_prob > 0.0
            && rng.random_bool(self.time_warp_prob.min(1.0))
            && let Some(&factor) = self.time_warp_factors.choose(rng)
        {
            out = time_warp(&out, factor);
        }
        if let Some(t) = self.tempo {
            let (lo, hi) = t.range;
            let factor = if lo > 0.0 && lo < hi {
                rng.random_range(lo.ln()..hi.ln()).exp()
            } else {
                1.0
            };
            let max = t.max_shift.max(0.0) * out.len() as f64;
            let shift = if max > 0.0 {
                rng.random_range(-max..max)
            } else {
                0.0
            };
            out = retime(&out, factor, shift);
        }
        if self.relative_jitter > 0.0 {
            out.iter_mut()
                .for_each(|f| geometry::jitter_relative(f, self.relative_jitter, rng));
        }
        if self.duplicate_prob > 0.0 && rng.random_bool(self.duplicate_prob.min(1.0)) {
            out = duplicate_15fps(&out);
        }
        if let Some(d) = self.hand_dropout {
            hand_dropout(&mut out, d, rng);
        }
        (out, label)
    }
}

/// Apply `op` to every value of every present part.
fn map_present(f: &mut Frame, mut op: impl FnMut(f32) -> f32) {
    for &part in f.layout().parts() {
        let Some(v) = f.part(part) else { continue };
        let new: Vec<f32> = v.iter().map(|x| op(*x)).collect();
        f.set_part(part, &new);
    }
}

#[cfg(test)]
mod tests;
