//! Time: a clip played at another tempo and onset, and 15 FPS footage upsampled to 30. The paper's time
//! warp is the special case without a shift. Every function samples the clip back at its own length,
//! holding the edge frames where the source runs out (`sdg11::length::sample_at`).

use serde::{Deserialize, Serialize};

use crate::keypoints::Frame;
use crate::sdg11::length::sample_at;

/// Tempo and onset of a clip: the clip is played `factor` times slower (log-uniform in `range`) about
/// its centre and moved by up to `max_shift` of its length earlier or later, then sampled back at its
/// own length (edge frames held where the source runs out).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Tempo {
    pub range: (f64, f64),
    pub max_shift: f64,
}

/// Stretch the clip in time by `factor` around its centre and sample it back at the same length:
/// output frame `i` shows source time `c + (i - c) / factor`, clamped to the clip.
pub fn time_warp(frames: &[Frame], factor: f64) -> Vec<Frame> {
    retime(frames, factor, 0.0)
}

/// Like [`time_warp`], and moved by `shift` frames: output frame `i` shows source time
/// `c + (i - c) / factor + shift`, clamped to the clip (a positive shift starts later in the source: an
/// earlier onset).
pub fn retime(frames: &[Frame], factor: f64, shift: f64) -> Vec<Frame> {
    if frames.len() < 2 || factor <= 0.0 || !shift.is_finite() {
        return frames.to_vec();
    }
    let c = (frames.len() - 1) as f64 / 2.0;
    (0..frames.len())
        .map(|i| sample_at(frames, c + (i as f64 - c) / factor + shift))
        .collect()
}

/// 15 FPS footage upsampled to 30: every odd frame repeats the even frame before it.
pub fn duplicate_15fps(frames: &[Frame]) -> Vec<Frame> {
    (0..frames.len()).map(|i| frames[i - i % 2].clone()).collect()
}
