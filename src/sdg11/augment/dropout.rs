//! Hands lost in bursts, as an extractor loses them under water (a hand turns edge-on, leaves the
//! picture, the water clouds it): per hand, a two-state chain per frame. A burst starts with
//! `start_prob` and ends with probability `1 / mean_burst`, so bursts have the geometric lengths of a
//! detector's outages rather than one fixed span.

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::keypoints::{Frame, Part};

/// Bursty drop-out of each hand independently, like a detector losing a hand for several frames.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HandDropout {
    /// Probability per frame that a burst starts (for a hand that is currently seen).
    pub start_prob: f64,
    /// Mean burst length in frames (geometric).
    pub mean_burst: f64,
}

pub fn hand_dropout(frames: &mut [Frame], d: HandDropout, rng: &mut impl Rng) {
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
