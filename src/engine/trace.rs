//! Recorded model outputs of a stream, replayed through a [`Decider`] under another config: tuning
//! searches thresholds and weights over a recording without running the recognisers again.

use std::ops::Range;

use crate::arbiter::Stillness;
use crate::keypoints::Coverage;

use super::{Decider, Decision, StepInput};

#[derive(Debug, Clone)]
struct TraceStep {
    /// Frames pushed before this step's decision (the step follows frame `after - 1`).
    after: usize,
    sttr: Option<Range<usize>>,
    sttr_coverage: f32,
    filled: usize,
    real_frames: usize,
    motion: f32,
    stillness: Stillness,
    coverage: Coverage,
    frames: Range<u64>,
    t: f64,
}

/// Per-frame MLP logits and per-step ST-TR logits of one stream. The step schedule (window, stride,
/// minimum fill) is the recording config's; replays change everything after the recognisers.
#[derive(Debug, Clone, Default)]
pub struct Trace {
    mlp: Vec<f32>,
    mlp_at: Vec<Option<usize>>,
    sttr: Vec<f32>,
    steps: Vec<TraceStep>,
}

impl Trace {
    pub(super) fn push_frame(&mut self, logits: Option<&[f32]>) {
        self.mlp_at.push(logits.map(|l| {
            let at = self.mlp.len();
            self.mlp.extend_from_slice(l);
            at
        }));
    }

    pub(super) fn push_step(&mut self, input: &StepInput) {
        let sttr = input.sttr_logits.map(|l| {
            let at = self.sttr.len();
            self.sttr.extend_from_slice(l);
            at..at + l.len()
        });
        self.steps.push(TraceStep {
            after: self.mlp_at.len(),
            sttr,
            sttr_coverage: input.sttr_coverage,
            filled: input.filled,
            real_frames: input.real_frames,
            motion: input.motion,
            stillness: input.stillness,
            coverage: input.coverage,
            frames: input.frames.clone(),
            t: input.t,
        });
    }

    pub fn frames(&self) -> usize {
        self.mlp_at.len()
    }

    pub fn steps(&self) -> usize {
        self.steps.len()
    }

    /// The decisions `decider` makes on this stream (it is reset first). `mlp_classes` is the MLP's
    /// output count.
    pub fn replay(&self, decider: &mut Decider, mlp_classes: usize) -> Vec<Decision> {
        decider.reset();
        let mut out = Vec::with_capacity(self.steps.len());
        let mut next = 0;
        for s in &self.steps {
            while next < s.after {
                decider.push_mlp(self.mlp_at[next].map(|at| &self.mlp[at..at + mlp_classes]));
                next += 1;
            }
            let input = StepInput {
                sttr_logits: s.sttr.clone().map(|r| &self.sttr[r]),
                sttr_coverage: s.sttr_coverage,
                filled: s.filled,
                real_frames: s.real_frames,
                motion: s.motion,
                stillness: s.stillness,
                coverage: s.coverage,
                frames: s.frames.clone(),
                t: s.t,
            };
            out.push(decider.step(&input));
        }
        out
    }
}
