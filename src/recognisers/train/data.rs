//! Training samples from a loaded data set: normalised windows for the sequence models and labelled
//! frames for the per-frame MLP, with the split into train / validation / held-out test.

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use crate::gesture::Gesture;
use crate::keypoints::{Frame, Normaliser};
use crate::sdg11::augment::Augment;
use crate::sdg11::{Clip, Dataset, Recording, split};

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

/// Clip and recording indices of each side. Validation is carved from the training side only.
#[derive(Debug, Clone, Default)]
pub struct Partition {
    pub train: Vec<usize>,
    pub val: Vec<usize>,
    pub test: Vec<usize>,
    pub rec_train: Vec<usize>,
    pub rec_val: Vec<usize>,
    pub rec_test: Vec<usize>,
}

/// Stratified held-out test split first (`holdout`, may be 0), then a stratified validation split of
/// what remains (`val_frac`). Recordings are shuffled and cut in the same proportions.
pub fn partition(ds: &Dataset, holdout: f64, val_frac: f64, seed: u64) -> Partition {
    let all: Vec<usize> = (0..ds.clips.len()).collect();
    let (rest, test) = if holdout > 0.0 {
        let s = split::stratified(&ds.clips, holdout, seed);
        (s.train, s.test)
    } else {
        (all, Vec::new())
    };
    let rest_clips: Vec<Clip> = rest.iter().map(|&i| ds.clips[i].clone()).collect();
    let inner = split::stratified(&rest_clips, val_frac, seed.wrapping_add(1));
    let train = inner.train.iter().map(|&i| rest[i]).collect();
    let val = inner.test.iter().map(|&i| rest[i]).collect();

    let mut recs: Vec<usize> = (0..ds.recordings.len()).collect();
    recs.shuffle(&mut ChaCha8Rng::seed_from_u64(seed.wrapping_add(2)));
    let n = recs.len();
    let n_test = if holdout > 0.0 && n >= 3 {
        ((n as f64 * holdout).round() as usize).max(1)
    } else {
        0
    };
    let n_val = if n - n_test >= 2 {
        ((n as f64 * val_frac).round() as usize).max(1)
    } else {
        0
    };
    Partition {
        train,
        val,
        test,
        rec_test: recs[..n_test].to_vec(),
        rec_val: recs[n_test..n_test + n_val].to_vec(),
        rec_train: recs[n_test + n_val..].to_vec(),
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

/// Sequence samples: one window per clip (augmented when `aug` is given), plus idle windows as `None`
/// when the model has a None class.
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
        match aug.as_mut() {
            Some((a, rng)) => normalise_into(norm, &a.apply(frames, rng), &mut s.x),
            None => normalise_into(norm, frames, &mut s.x),
        }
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
