//! Training samples from a loaded data set: normalised windows for the sequence models and labelled
//! frames for the per-frame MLP (the split into sides is `split`'s), with the None samples built from
//! the clips themselves (`sdg11::augment::negative`) beside the idle time of recordings.

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::gesture::Gesture;
use crate::keypoints::{Frame, Normaliser, Part};
use crate::sdg11::augment::Augment;
use crate::sdg11::augment::geometry::jitter_relative;
use crate::sdg11::augment::negative::{self, NegativeKind};
use crate::sdg11::{Clip, Recording};

/// None samples built from the gesture clips, so that a data set without idle recordings (SDG11)
/// still teaches the models to say None between signals.
#[derive(Debug, Clone, PartialEq)]
pub struct ClipNegatives {
    /// None windows per gesture clip (sequence models): drawn afresh every epoch on the training side,
    /// once (from their own seeds) on the validation and test sides.
    pub window_share: f64,
    /// None frames with the hands at rest per clip frame with a hand (the MLP).
    pub frame_share: f64,
    /// The kinds drawn from, uniformly among those a clip's sign allows.
    pub kinds: Vec<NegativeKind>,
}

impl Default for ClipNegatives {
    /// One None window for every two clips (a third of the sequence samples) and one rest frame for
    /// every seven hand frames: enough None that it is learnt, not so much that signs turn quiet.
    fn default() -> Self {
        ClipNegatives {
            window_share: 0.5,
            frame_share: 0.15,
            kinds: NegativeKind::ALL.to_vec(),
        }
    }
}

impl ClipNegatives {
    pub fn describe(&self) -> String {
        format!(
            "{:.2} None windows per clip ({}), {:.2} rest frames per hand frame",
            self.window_share,
            self.kinds.iter().map(|k| k.name()).collect::<Vec<_>>().join(", "),
            self.frame_share
        )
    }
}

/// Share of detector-like noise (of each part's size) on a built negative, so that a held frame is
/// not held to the last bit as no detector holds it.
const STILL_JITTER: f32 = 0.01;

/// `share` x (gesture clips) None windows, each from a clip drawn at random (augmented first when
/// `aug` is given, as a positive would be) and a kind drawn among those its sign allows.
pub fn negative_windows(
    clips: &[&Clip],
    opts: &ClipNegatives,
    aug: Option<&Augment>,
    rng: &mut ChaCha8Rng,
) -> Vec<Vec<Frame>> {
    let sources: Vec<&Clip> = clips
        .iter()
        .copied()
        .filter(|c| c.label != Gesture::None)
        .collect();
    let n = (sources.len() as f64 * opts.window_share.max(0.0)).round() as usize;
    let mut out = Vec::with_capacity(n);
    if sources.is_empty() || opts.kinds.is_empty() {
        return out;
    }
    let mut attempts = 0;
    while out.len() < n && attempts < 4 * n + 16 {
        attempts += 1;
        let clip = sources[rng.random_range(0..sources.len())];
        let sign = clip.label.default_kind();
        let allowed: Vec<NegativeKind> = opts
            .kinds
            .iter()
            .copied()
            .filter(|k| k.applies_to(sign))
            .collect();
        if allowed.is_empty() {
            continue;
        }
        let kind = allowed[rng.random_range(0..allowed.len())];
        let frames = match aug {
            Some(a) => a.apply_labelled(&clip.frames, clip.label, rng).0,
            None => clip.frames.clone(),
        };
        if let Some(mut neg) = negative::build(kind, &frames, sign, rng) {
            neg.frames
                .iter_mut()
                .for_each(|f| jitter_relative(f, STILL_JITTER, rng));
            out.push(neg.frames);
        }
    }
    out
}

/// `share` x (clip frames with a hand) frames with the hands brought to rest, each from a random clip
/// frame with a hand and a pose (the MLP's None beside frames without a hand).
pub fn rest_frames(clips: &[&Clip], share: f64, rng: &mut ChaCha8Rng) -> Vec<Frame> {
    let hand = |f: &Frame| f.is_present(Part::LeftHand) || f.is_present(Part::RightHand);
    let pool: Vec<&Frame> = clips
        .iter()
        .filter(|c| c.label != Gesture::None)
        .flat_map(|c| c.frames.iter())
        .filter(|f| hand(f) && f.is_present(Part::Pose))
        .collect();
    let n = (pool.len() as f64 * share.max(0.0)).round() as usize;
    if pool.is_empty() {
        return Vec::new();
    }
    (0..n)
        .map(|_| {
            let f = pool[rng.random_range(0..pool.len())];
            let mut r = negative::at_rest(f, rng.random_range(0.1..0.4), rng.random_range(0.0..0.15));
            jitter_relative(&mut r, STILL_JITTER, rng);
            r
        })
        .collect()
}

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
/// clip shows), plus idle windows (augmented likewise) and clip-built negatives (built from augmented
/// clips already) as `None` when the model has a None class.
pub fn windows(
    clips: &[&Clip],
    idle: &[&[Frame]],
    negatives: &[Vec<Frame>],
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
    for w in negatives {
        debug_assert_eq!(w.len() * f, s.len);
        normalise_into(norm, w, &mut s.x);
        s.y.push(Gesture::None.index() as u32);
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
/// labelled by the segment it lies in (None outside gestures), then the clip-built `rest` frames as
/// None. `max_idle_share` caps recording None frames relative to the gesture frames so that None does
/// not swamp the rest.
pub fn frames(
    clips: &[&Clip],
    recs: &[&Recording],
    rest: &[Frame],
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
    for fr in idle.into_iter().take(cap).chain(rest) {
        norm.apply_into(fr, &mut buf);
        s.push(&buf, Gesture::None.index() as u32);
    }
    s
}
