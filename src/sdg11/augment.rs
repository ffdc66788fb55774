//! Training-time augmentation: the paper's recipe (Gaussian jitter sigma 0.01, global scale 0.9..1.1,
//! time warp by 0.9 or 1.1 interpolated back to the clip length) plus underwater-style degradations
//! (bursty hand drop-out, 15 FPS footage duplicated to 30 FPS).
//!
//! Only detected parts are touched: a missing part stays missing (all zeros, flagged absent) through
//! every step, so jitter never turns a missing hand into a fake detection.

use rand::Rng;
use rand::seq::IndexedRandom;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use super::length::sample_at;
use crate::keypoints::{Frame, Part};

/// Bursty drop-out of each hand independently, like a detector losing a hand for several frames.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HandDropout {
    /// Probability per frame that a burst starts (for a hand that is currently seen).
    pub start_prob: f64,
    /// Mean burst length in frames (geometric).
    pub mean_burst: f64,
}

/// An augmentation recipe. [`Augment::paper`] is exactly the paper's; [`Augment::underwater`] adds
/// drop-out and frame duplication.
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
}

impl Default for Augment {
    fn default() -> Self {
        Augment::paper()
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
            hand_dropout: None,
            duplicate_prob: 0.0,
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

    /// No change at all (for switching augmentation off without special cases).
    pub fn none() -> Self {
        Augment {
            jitter_sigma: 0.0,
            scale_range: None,
            time_warp_factors: Vec::new(),
            time_warp_prob: 0.0,
            hand_dropout: None,
            duplicate_prob: 0.0,
        }
    }

    /// An augmented copy of a clip, same length. Steps in the paper's order (jitter, scale, warp), then
    /// duplication and drop-out.
    pub fn apply(&self, frames: &[Frame], rng: &mut impl Rng) -> Vec<Frame> {
        let mut out = frames.to_vec();
        if out.is_empty() {
            return out;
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
        if self.duplicate_prob > 0.0 && rng.random_bool(self.duplicate_prob.min(1.0)) {
            out = duplicate_15fps(&out);
        }
        if let Some(d) = self.hand_dropout {
            hand_dropout(&mut out, d, rng);
        }
        out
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

/// Stretch the clip in time by `factor` around its centre and sample it back at the same length:
/// output frame `i` shows source time `c + (i - c) / factor`, clamped to the clip.
pub fn time_warp(frames: &[Frame], factor: f64) -> Vec<Frame> {
    if frames.len() < 2 || factor <= 0.0 {
        return frames.to_vec();
    }
    let c = (frames.len() - 1) as f64 / 2.0;
    (0..frames.len())
        .map(|i| sample_at(frames, c + (i as f64 - c) / factor))
        .collect()
}

/// 15 FPS footage upsampled to 30: every odd frame repeats the even frame before it.
pub fn duplicate_15fps(frames: &[Frame]) -> Vec<Frame> {
    (0..frames.len()).map(|i| frames[i - i % 2].clone()).collect()
}

fn hand_dropout(frames: &mut [Frame], d: HandDropout, rng: &mut impl Rng) {
    let end_prob = (1.0 / d.mean_burst.max(1.0)).min(1.0);
    let start_prob = d.start_prob.clamp(0.0, 1.0);
    for part in [Part::LeftHand, Part::RightHand] {
        let mut in_burst = false;
        for f in frames.iter_mut() {
            in_burst = if in_burst {
                !rng.random_bool(end_prob)
            } else {
                rng.random_bool(start_prob)
            };
            if in_burst {
                f.clear_part(part);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::keypoints::{Coverage, Layout};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn clip(n: usize) -> Vec<Frame> {
        (0..n)
            .map(|i| {
                let mut f = Frame::empty(Layout::Holistic);
                f.set_part(Part::Pose, &[0.5 + i as f32 * 0.001; 99]);
                if i % 3 != 0 {
                    f.set_part(Part::RightHand, &[0.4; 63]);
                }
                f
            })
            .collect()
    }

    #[test]
    fn missing_parts_stay_missing_and_seeded() {
        let c = clip(60);
        let a = Augment::paper();
        let out = a.apply(&c, &mut ChaCha8Rng::seed_from_u64(1));
        assert_eq!(out.len(), 60);
        for f in &out {
            assert!(!f.is_present(Part::LeftHand));
            assert!(f.values()[99..162].iter().all(|v| *v == 0.0));
        }
        assert_eq!(out, a.apply(&c, &mut ChaCha8Rng::seed_from_u64(1)));
        assert_ne!(out, a.apply(&c, &mut ChaCha8Rng::seed_from_u64(2)));
        // Jitter and scale changed the present values.
        assert!(out.iter().zip(&c).any(|(o, i)| o.values()[0] != i.values()[0]));
    }

    #[test]
    fn jitter_has_the_papers_sigma() {
        let c = clip(60);
        let a = Augment {
            jitter_sigma: 0.01,
            ..Augment::none()
        };
        let out = a.apply(&c, &mut ChaCha8Rng::seed_from_u64(3));
        let d: Vec<f32> = out
            .iter()
            .zip(&c)
            .flat_map(|(o, i)| {
                o.values()[..99]
                    .iter()
                    .zip(&i.values()[..99])
                    .map(|(x, y)| x - y)
                    .collect::<Vec<_>>()
            })
            .collect();
        let n = d.len() as f32;
        let mean = d.iter().sum::<f32>() / n;
        let sd = (d.iter().map(|x| (x - mean).powi(2)).sum::<f32>() / n).sqrt();
        assert!(
            mean.abs() < 0.001 && (sd - 0.01).abs() < 0.001,
            "mean {mean} sd {sd}"
        );
    }

    #[test]
    fn scale_stays_in_range() {
        let c = clip(10);
        let a = Augment {
            scale_range: Some((0.9, 1.1)),
            ..Augment::none()
        };
        for seed in 0..50 {
            let out = a.apply(&c, &mut ChaCha8Rng::seed_from_u64(seed));
            let s = out[0].values()[0] / c[0].values()[0];
            assert!((0.9..1.1).contains(&s), "{s}");
        }
    }

    #[test]
    fn time_warp_changes_speed_about_the_centre() {
        let c = clip(61);
        let slow = time_warp(&c, 1.1);
        let fast = time_warp(&c, 0.9);
        assert_eq!(slow.len(), 61);
        // Centre frame unchanged; the stretched clip covers less of the source, the compressed more.
        assert_eq!(slow[30].values()[0], c[30].values()[0]);
        let span = |v: &[Frame]| v[60].values()[0] - v[0].values()[0];
        assert!(span(&slow) < span(&c) && span(&fast) > span(&slow));
        assert_eq!(fast[0], c[0]);
    }

    #[test]
    fn dropout_and_duplication() {
        let c = clip(600);
        let a = Augment {
            hand_dropout: Some(HandDropout {
                start_prob: 0.05,
                mean_burst: 8.0,
            }),
            ..Augment::none()
        };
        let out = a.apply(&c, &mut ChaCha8Rng::seed_from_u64(5));
        let before = Coverage::of(&c).right_hand;
        let after = Coverage::of(&out).right_hand;
        assert!(after < before - 0.1, "{before} -> {after}");
        assert!(
            out.iter()
                .zip(&c)
                .all(|(o, i)| o.is_present(Part::Pose) == i.is_present(Part::Pose))
        );
        let d = duplicate_15fps(&c);
        assert_eq!(d[1], c[0]);
        assert_eq!(d[2], c[2]);
        assert_eq!(d[3], c[2]);
    }
}
