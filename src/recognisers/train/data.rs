//! Training samples from a loaded data set: normalised windows for the sequence models and labelled
//! frames for the per-frame MLP (the split into sides is `split`'s).

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use crate::gesture::Gesture;
use crate::keypoints::{Frame, Normaliser};
use crate::sdg11::augment::Augment;
use crate::sdg11::{Clip, Recording};

/// A dense batch source: `n` samples of `len` values each, labels as class indices.
#[derive(Debug, Clone, Default)]
pub struct Samples {
    pub x: Vec<f32>,
    pub y: Vec<u32>,
    pub len: usize,
}

impl Samples {
    pub fn new(len: usize) -> Samples {
        Samples {
            x: Vec::new(),
            y: Vec::new(),
            len,
        }
    }
    pub fn n(&self) -> usize {
        self.y.len()
    }
    pub fn push(&mut self, values: &[f32], label: u32) {
        debug_assert_eq!(values.len(), self.len);
        self.x.extend_from_slice(values);
        self.y.push(label);
    }
}

/// Normalise a run of frames into `out` (frames x features).
pub fn normalise_into(norm: &Normaliser, frames: &[Frame], out: &mut Vec<f32>) {
    let f = norm.layout.len();
    let start = out.len();
    out.resize(start + frames.len() * f, 0.0);
    for (frame, dst) in frames.iter().zip(out[start..].chunks_exact_mut(f)) {
        norm.apply_into(frame, dst);
    }
}

/// Windows of idle (NONE) segments of recordings, `window` frames at a stride of half a window.
pub fn idle_windows<'a>(recs: impl IntoIterator<Item = &'a Recording>, window: usize) -> Vec<&'a [Frame]> {
    let mut out = Vec::new();
    for rec in recs {
        for seg in rec.segments.iter().filter(|s| s.label == Gesture::None) {
            let end = seg.end.min(rec.frames.len());
            let mut s = seg.start;
            while s + window <= end {
                out.push(&rec.frames[s..s + window]);
                s += (window / 2).max(1);
            }
        }
    }
    out
}

/// Sequence samples: one window per clip (augmented when `aug` is given, with the label the augmented
/// clip shows), plus idle windows as `None` when the model has a None class.
pub fn windows(
    clips: &[&Clip],
    idle: &[&[Frame]],
    norm: &Normaliser,
    aug: Option<(&Augment, &mut ChaCha8Rng)>,
) -> Samples {
    let f = norm.layout.len();
    let window = clips
        .first()
        .map(|c| c.frames.len())
        .or(idle.first().map(|w| w.len()))
        .unwrap_or(0);
    let mut s = Samples::new(window * f);
    let mut aug = aug;
    let mut push = |frames: &[Frame], label: Gesture, s: &mut Samples| {
        let start = s.x.len();
        let label = match aug.as_mut() {
            Some((a, rng)) => {
                let (frames, label) = a.apply_labelled(frames, label, rng);
                normalise_into(norm, &frames, &mut s.x);
                label
            }
            None => {
                normalise_into(norm, frames, &mut s.x);
                label
            }
        };
        debug_assert_eq!(s.x.len() - start, s.len);
        s.y.push(label.index() as u32);
    };
    for c in clips {
        push(&c.frames, c.label, &mut s);
    }
    for w in idle {
        push(w, Gesture::None, &mut s);
    }
    s
}

/// The label the per-frame MLP learns for one frame: the gesture when a hand is seen, else None.
pub fn frame_label(frame: &Frame, gesture: Gesture) -> Gesture {
    let hand = frame.is_present(crate::keypoints::Part::LeftHand)
        || frame.is_present(crate::keypoints::Part::RightHand);
    if hand { gesture } else { Gesture::None }
}

/// Per-frame samples: every clip frame (labelled by [`frame_label`]) and every recording frame,
/// labelled by the segment it lies in (None outside gestures). `max_idle_share` caps recording None
/// frames relative to the gesture frames so that None does not swamp the rest.
pub fn frames(
    clips: &[&Clip],
    recs: &[&Recording],
    norm: &Normaliser,
    max_idle_share: f64,
    seed: u64,
) -> Samples {
    let f = norm.layout.len();
    let mut s = Samples::new(f);
    let mut buf = vec![0f32; f];
    for c in clips {
        for fr in &c.frames {
            norm.apply_into(fr, &mut buf);
            s.push(&buf, frame_label(fr, c.label).index() as u32);
        }
    }
    let mut idle: Vec<&Frame> = Vec::new();
    for rec in recs {
        let mut labels = vec![Gesture::None; rec.frames.len()];
        for seg in &rec.segments {
            for l in labels
                .iter_mut()
                .take(seg.end.min(rec.frames.len()))
                .skip(seg.start)
            {
                *l = seg.label;
            }
        }
        for (fr, g) in rec.frames.iter().zip(labels) {
            let g = frame_label(fr, g);
            if g == Gesture::None {
                idle.push(fr);
            } else {
                norm.apply_into(fr, &mut buf);
                s.push(&buf, g.index() as u32);
            }
        }
    }
    let cap = ((s.n() as f64) * max_idle_share).ceil() as usize;
    idle.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
    for fr in idle.into_iter().take(cap) {
        norm.apply_into(fr, &mut buf);
        s.push(&buf, Gesture::None.index() as u32);
    }
    s
}
