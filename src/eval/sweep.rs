//! Robustness sweeps: the test clips corrupted at increasing levels and classified again.
//!
//! Hand drop-out removes both hands from a share of frames (each frame independently), as a detector
//! losing the hands in murky water does; jitter adds Gaussian noise to every present keypoint value.
//! Corruption is seeded per clip and level, so every model sees the very same corrupted frames.

use std::collections::BTreeMap;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use super::EvalError;
use super::clips::evaluate_parallel;
use super::report::SweepPoint;
use crate::config::Config;
use crate::keypoints::{Frame, Part};
use crate::recognisers::Bundle;
use crate::sdg11::Clip;

/// The paper's range of hand drop-out (0 to 65% of frames without hands).
pub const HAND_DROPOUT_LEVELS: [f64; 8] = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.65];
/// Jitter sigma from 0 to 0.02 (normalised image units; the paper's augmentation uses 0.01).
pub const JITTER_LEVELS: [f64; 6] = [0.0, 0.004, 0.008, 0.012, 0.016, 0.02];

/// A way of corrupting frames.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Corruption {
    /// Remove both hands from each frame with this probability.
    HandDropout(f64),
    /// Add N(0, sigma) to every present value.
    Jitter(f64),
}

/// Corrupt a clip's frames.
pub fn corrupt(frames: &[Frame], c: Corruption, rng: &mut impl Rng) -> Vec<Frame> {
    match c {
        Corruption::HandDropout(p) => {
            let p = p.clamp(0.0, 1.0);
            frames
                .iter()
                .map(|f| {
                    let mut f = f.clone();
                    if p > 0.0 && rng.random_bool(p) {
                        f.clear_part(Part::LeftHand);
                        f.clear_part(Part::RightHand);
                    }
                    f
                })
                .collect()
        }
        Corruption::Jitter(sigma) => {
            let Ok(normal) = Normal::new(0.0f32, sigma.max(0.0) as f32) else {
                return frames.to_vec();
            };
            frames
                .iter()
                .map(|f| {
                    let mut out = f.clone();
                    if sigma > 0.0 {
                        for &part in f.layout().parts() {
                            if let Some(values) = f.part(part) {
                                let noisy: Vec<f32> = values.iter().map(|v| v + normal.sample(rng)).collect();
                                out.set_part(part, &noisy);
                            }
                        }
                    }
                    out
                })
                .collect()
        }
    }
}

/// Accuracy and macro F1 of every model at each level of one corruption.
#[allow(clippy::too_many_arguments)]
pub fn sweep(
    bundle: &Bundle,
    config: &Config,
    clips: &[&Clip],
    levels: &[f64],
    make: impl Fn(f64) -> Corruption,
    seed: u64,
    tick: &(dyn Fn() + Sync),
) -> Result<Vec<SweepPoint>, EvalError> {
    let mut points = Vec::with_capacity(levels.len());
    for (li, &level) in levels.iter().enumerate() {
        let corrupted: Vec<Clip> = clips
            .iter()
            .enumerate()
            .map(|(ci, c)| {
                let mut rng = ChaCha8Rng::seed_from_u64(seed ^ ((li as u64) << 32) ^ ci as u64);
                Clip {
                    frames: corrupt(&c.frames, make(level), &mut rng),
                    ..(*c).clone()
                }
            })
            .collect();
        let refs: Vec<&Clip> = corrupted.iter().collect();
        let results = evaluate_parallel(bundle, config, &refs, 0, tick)?;
        let mut accuracy = BTreeMap::new();
        let mut macro_f1 = BTreeMap::new();
        for (m, c) in &results.confusion {
            accuracy.insert(m.key().to_string(), c.accuracy());
            macro_f1.insert(m.key().to_string(), c.macro_f1());
        }
        points.push(SweepPoint {
            level,
            accuracy,
            macro_f1,
        });
    }
    Ok(points)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::keypoints::Layout;

    fn frames() -> Vec<Frame> {
        let raw: Vec<f64> = (0..Layout::Holistic.len())
            .map(|i| 0.1 + i as f64 * 1e-3)
            .collect();
        vec![Frame::from_values(&raw).unwrap(); 200]
    }

    #[test]
    fn dropout_removes_hands_at_the_asked_rate_and_keeps_the_pose() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let out = corrupt(&frames(), Corruption::HandDropout(0.5), &mut rng);
        let dropped = out.iter().filter(|f| !f.is_present(Part::LeftHand)).count();
        assert!((70..130).contains(&dropped), "{dropped}");
        assert!(out.iter().all(|f| f.is_present(Part::Pose)));
        assert!(
            out.iter()
                .all(|f| f.is_present(Part::LeftHand) == f.is_present(Part::RightHand))
        );
        let none = corrupt(&frames(), Corruption::HandDropout(0.0), &mut rng);
        assert_eq!(none, frames());
    }

    #[test]
    fn jitter_moves_present_values_by_about_sigma() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let src = frames();
        let out = corrupt(&src, Corruption::Jitter(0.01), &mut rng);
        let diffs: Vec<f32> = src
            .iter()
            .zip(&out)
            .flat_map(|(a, b)| a.values().iter().zip(b.values()).map(|(x, y)| y - x))
            .collect();
        let rms = (diffs.iter().map(|d| d * d).sum::<f32>() / diffs.len() as f32).sqrt();
        assert!((0.009..0.011).contains(&rms), "{rms}");
    }
}
