//! Confidence-weighted, kind-aware fusion of the ST-TR and MLP outputs, the joint rejection that makes
//! every command but STOP earn the agreement of both, and the decision policy that turns fused scores
//! into debounced decisions. Works on probability vectors over `Gesture::ALL`; the streaming
//! engine feeds it. The maths is in `docs/arbiter.md`.

pub mod calibration;
mod decider;
pub mod fusion;
pub mod gate;
pub mod held;
pub mod history;
pub mod policy;

pub use calibration::{confidence, fit_temperature, softmax_into};
pub use decider::{ClipLogits, ClipScores, Decider, Decision, StepInput};
pub use fusion::{Evidence, Fuser, Weights};
pub use gate::{Gate, Joint};
pub use held::Stillness;
pub use policy::{Policy, Step};

/// Index and value of the largest and second largest entries (`(best, p1, p2)`); ties keep the lower index.
pub fn top2(p: &[f32]) -> (usize, f32, f32) {
    let (mut best, mut p1, mut p2) = (0, f32::NEG_INFINITY, f32::NEG_INFINITY);
    for (i, &v) in p.iter().enumerate() {
        if v > p1 {
            p2 = p1;
            p1 = v;
            best = i;
        } else if v > p2 {
            p2 = v;
        }
    }
    (best, p1, p2.max(0.0))
}
