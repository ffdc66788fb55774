//! Whether the signing hand is held and the body faces the camera: the evidence of `[gate]`'s hold and
//! turn rules (docs/arbiter.md, "Joint rejection").
//!
//! A static sign is a *held* hand shape: once it has formed, the hand stays where it is and as it is
//! (wrist against the body, the hand's own shape and orientation), while waving, rocking a hand ("not
//! OK"), swimming strokes and handling gear move it. Each frame places five landmarks of each detected
//! hand (the wrist and the thumb, index, middle and pinky tips the shape is made of) in the frame's body
//! frame (`engine::motion`: camera pan, zoom, roll and shake cancel there). Over the last
//! [`HOLD_FRAMES`] frames, a hand's *hold motion* is, per landmark, the median distance of its positions
//! from their (coordinate-wise) median position, averaged over the five, in body lengths. Medians,
//! because the detectors' failures are short and large (a left/right swap, a mis-fit of a few frames)
//! and must not read as a moving hand; a wave or a rocking hand moves it in most frames. Translation
//! moves all five landmarks, turning the hand about the wrist moves the fingertips. The measure is
//! that of the *raised* hand: of the hands detected in at least [`MIN_HELD_FRAMES`] of those frames, the
//! one whose wrist is highest against the body (a sign is given with the hand up, the other hangs or
//! rests).
//! Whether any hand is up is known only when both are measured: with one, the other may be the signing
//! hand, lost to the detector for a few frames. So the step also reads the *highest tip*: the highest
//! either hand's index fingertip came over the same frames, and only when both hands are measured. Not
//! a median: it serves STOP's place rule, which must let STOP through as soon as a hand comes up (a
//! median lags the hand by half the frames), and a wild frame can only let a STOP through.
//!
//! A sign is given to a buddy or the camera: the diver faces it. Swimming turns the body side-on and
//! prone, which changes the ratio of the shoulder width to the torso length the camera sees
//! (`BodyFrame::facing`) by a large factor, while pan, zoom and roll leave it unchanged and an orbit
//! changes it slowly. The window's *turn* is the 90th over the 10th percentile of that ratio over the
//! window's frames with a pose (percentiles, for the same reason as above).
//!
//! ME points at the chest with the index finger, or lays the flat hand or the fingertips on it; a fist
//! held at the chest is "low on air". The raised hand's *index reach* is how far its index fingertip
//! reaches from the wrist, over the distance of the index knuckle from the wrist, in three dimensions
//! (the hand model's depth beside x and y: a finger pointed at the chest, away from a camera the diver
//! faces, is foreshortened in the picture but not in depth). A straight finger reaches about 1.9
//! knuckle distances, bunched fingertips about 1.6; a finger curled into a fist folds back to under 1.
//! Both distances span the palm, where the finger's own short segments would be lost in the detectors'
//! jitter, and the step reads them from the hand's median shape over the same frames as the hold
//! motion (the knuckle and the fingertip each at its coordinate-wise median position about the wrist):
//! a held sign holds its shape, so the jitter of a small hand far away averages down before the ratio
//! is taken, and a few frames of a mis-fit do not count.

use crate::arbiter::Stillness;
use crate::keypoints::{Frame, Part};

use super::motion::{BodyFrame, body_frame, hand_point};

/// Hand landmarks whose spread makes the hold motion: the wrist and the thumb, index, middle and pinky
/// tips (MediaPipe hand indices).
pub const HOLD_LANDMARKS: [usize; 5] = [0, 4, 8, 12, 20];

/// Position of the index fingertip in [`HOLD_LANDMARKS`].
const INDEX_TIP: usize = 2;

/// Frames the hold motion looks back over: a third of a second at 30 FPS, so that a hand that has just
/// stopped counts as held that soon.
pub const HOLD_FRAMES: usize = 10;

/// Fewest of the [`HOLD_FRAMES`] frames a hand must be detected in for its hold motion to count.
pub const MIN_HELD_FRAMES: usize = 5;

/// A hand's [`HOLD_LANDMARKS`] in a frame's body frame (body lengths from the shoulder midpoint, y down).
pub type HandPoints = [[f32; 2]; HOLD_LANDMARKS.len()];

/// The wrist, index knuckle and index fingertip (MediaPipe hand indices).
const REACH: [usize; 3] = [0, 5, 8];

/// A hand's index knuckle and fingertip relative to its wrist (image widths, y scaled by `ASPECT`, the
/// hand model's depth as z).
type Reach = [[f32; 3]; 2];

/// One frame: each hand's landmarks in the body frame and its index reach, and the body's facing
/// ratio.
#[derive(Debug, Clone, Copy, Default)]
struct Sample {
    hands: [Option<HandPoints>; 2],
    index: [Option<Reach>; 2],
    facing: Option<f32>,
}

fn sample(frame: &Frame) -> Sample {
    let Some(body) = body_frame(frame) else {
        return Sample::default();
    };
    Sample {
        hands: hands_in(&body, frame),
        index: [Part::LeftHand, Part::RightHand].map(|h| reach_vectors(frame, h)),
        facing: (body.facing.is_finite() && body.facing > 0.0).then_some(body.facing),
    }
}

fn reach_vectors(frame: &Frame, hand: Part) -> Option<Reach> {
    let mut at = [[0.0f32; 3]; REACH.len()];
    for (a, &l) in at.iter_mut().zip(&REACH) {
        let [x, y] = hand_point(frame, hand, l)?;
        let z = frame.landmark(hand, l)?[2];
        if !z.is_finite() {
            return None;
        }
        *a = [x, y, z];
    }
    let from_wrist = |p: [f32; 3]| std::array::from_fn(|k| p[k] - at[0][k]);
    Some([from_wrist(at[1]), from_wrist(at[2])])
}

/// Fingertip distance over knuckle distance from the wrist; `None` for a knuckle on the wrist.
fn reach_ratio(r: &Reach) -> Option<f32> {
    let norm = |v: [f32; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    let knuckle = norm(r[0]);
    (knuckle.is_finite() && knuckle > 1e-6).then(|| norm(r[1]) / knuckle)
}

/// Each hand's landmarks placed in `body` (left, right); `None` for a hand not detected.
fn hands_in(body: &BodyFrame, frame: &Frame) -> [Option<HandPoints>; 2] {
    let hand = |part: Part| {
        let mut out = [[0.0; 2]; HOLD_LANDMARKS.len()];
        for (o, &l) in out.iter_mut().zip(&HOLD_LANDMARKS) {
            *o = body.place(hand_point(frame, part, l)?);
        }
        Some(out)
    };
    [hand(Part::LeftHand), hand(Part::RightHand)]
}

/// Each hand's [`HOLD_LANDMARKS`] in the frame's body frame (left, right), what the hold motion is
/// measured on; both `None` without a pose to place them by.
pub fn hand_points(frame: &Frame) -> [Option<HandPoints>; 2] {
    body_frame(frame).map_or([None, None], |body| hands_in(&body, frame))
}

/// Median of `v` (mean of the middle two for an even length), sorting it in place; `v` must not be
/// empty.
pub fn median(v: &mut [f32]) -> f32 {
    v.sort_unstable_by(f32::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

/// Median of `values`, collected into `scratch` (no allocation within its capacity); `None` for none.
fn median_of(scratch: &mut Vec<f32>, values: impl Iterator<Item = f32>) -> Option<f32> {
    scratch.clear();
    scratch.extend(values);
    (!scratch.is_empty()).then(|| median(scratch))
}

/// Which hand (0 left, 1 right) is the raised one over the frames `recent` yields (each frame's
/// [`hand_points`]): of the hands placed in at least [`MIN_HELD_FRAMES`] of them, the one whose wrist
/// is highest against the body on average. `None` when neither hand is.
pub fn raised_hand<'a, I>(recent: impl Fn() -> I) -> Option<usize>
where
    I: Iterator<Item = &'a [Option<HandPoints>; 2]>,
{
    let mut raised: Option<(f32, usize)> = None;
    for h in 0..2 {
        let placed = recent().filter_map(|s| s[h]);
        let (n, y) = placed.fold((0usize, 0.0f32), |(n, y), p| (n + 1, y + p[0][1]));
        if n < MIN_HELD_FRAMES {
            continue;
        }
        let y = y / n as f32;
        if raised.is_none_or(|(best, _)| y < best) {
            raised = Some((y, h));
        }
    }
    raised.map(|(_, h)| h)
}

/// The window's hand samples, oldest first, beside its frame ring (same capacity, same resets). Neither
/// pushing nor measuring allocates.
#[derive(Debug, Clone)]
pub struct HoldRing {
    slots: Vec<Sample>,
    head: usize,
    filled: usize,
    scratch: Vec<f32>,
}

impl HoldRing {
    pub fn new(len: usize) -> HoldRing {
        let len = len.max(1);
        HoldRing {
            slots: vec![Sample::default(); len],
            head: 0,
            filled: 0,
            scratch: Vec::with_capacity(len.max(HOLD_FRAMES)),
        }
    }

    pub fn clear(&mut self) {
        self.head = 0;
        self.filled = 0;
    }

    pub fn push(&mut self, frame: &Frame) {
        self.slots[self.head] = sample(frame);
        self.head = (self.head + 1) % self.slots.len();
        self.filled = (self.filled + 1).min(self.slots.len());
    }

    /// The newest `n` samples (fewer while filling), newest first.
    fn recent(slots: &[Sample], head: usize, filled: usize, n: usize) -> impl Iterator<Item = &Sample> {
        let len = slots.len();
        (0..n.min(filled)).map(move |k| &slots[(head + len - 1 - k) % len])
    }

    /// Both measures at the newest frame (module docs).
    pub fn measure(&mut self) -> Stillness {
        let (slots, head, filled) = (&self.slots[..], self.head, self.filled);
        let recent = |n| Self::recent(slots, head, filled, n);
        let scratch = &mut self.scratch;
        let raised = raised_hand(|| recent(HOLD_FRAMES).map(|s| &s.hands));
        // The highest either index fingertip came over the frames, known only when both hands are
        // measured (module docs).
        let both =
            (0..2).all(|h| recent(HOLD_FRAMES).filter(|s| s.hands[h].is_some()).count() >= MIN_HELD_FRAMES);
        let highest_tip = both
            .then(|| {
                recent(HOLD_FRAMES)
                    .flat_map(|s| s.hands.iter().flatten().map(|p| p[INDEX_TIP][1]))
                    .reduce(f32::min)
            })
            .flatten();
        let tip = raised.and_then(|h| {
            let mut at = [0.0f32; 2];
            for (a, axis) in at.iter_mut().zip(0..2) {
                *a = median_of(
                    scratch,
                    recent(HOLD_FRAMES).filter_map(|s| s.hands[h].map(|p| p[INDEX_TIP][axis])),
                )?;
            }
            Some(at)
        });
        let index_reach = raised.and_then(|h| {
            // The knuckle and the fingertip each at its coordinate-wise median position about the
            // wrist over the frames: the detectors' jitter averages down before the ratio is taken.
            let mut r: Reach = [[0.0; 3]; 2];
            for (p, point) in r.iter_mut().enumerate() {
                for (k, c) in point.iter_mut().enumerate() {
                    *c = median_of(
                        scratch,
                        recent(HOLD_FRAMES).filter_map(|s| s.index[h].map(|v| v[p][k])),
                    )?;
                }
            }
            reach_ratio(&r)
        });
        let hand_motion = raised.and_then(|h| {
            // Each fingertip relative to the wrist: the hand's own shape and orientation, whatever the
            // wrist does (and whatever the pose model's shoulders do, which would add their noise).
            let tip = |p: &HandPoints, l: usize, axis: usize| p[l][axis] - p[0][axis];
            let mut sum = 0.0;
            for l in 1..HOLD_LANDMARKS.len() {
                let mut centre = [0.0f32; 2];
                for (c, axis) in centre.iter_mut().zip(0..2) {
                    *c = median_of(
                        scratch,
                        recent(HOLD_FRAMES).filter_map(|s| s.hands[h].map(|p| tip(&p, l, axis))),
                    )?;
                }
                let spread = recent(HOLD_FRAMES)
                    .filter_map(|s| s.hands[h])
                    .map(|p| (tip(&p, l, 0) - centre[0]).hypot(tip(&p, l, 1) - centre[1]));
                sum += median_of(scratch, spread)?;
            }
            Some(sum / (HOLD_LANDMARKS.len() - 1) as f32)
        });
        scratch.clear();
        scratch.extend(recent(filled).filter_map(|s| s.facing));
        let turn = if scratch.len() < 2 {
            1.0
        } else {
            scratch.sort_unstable_by(f32::total_cmp);
            let q = |x: f32| scratch[((scratch.len() - 1) as f32 * x).round() as usize];
            (q(0.9) / q(0.1)).max(1.0)
        };
        Stillness {
            hand_motion,
            turn,
            tip,
            index_reach,
            highest_tip,
        }
    }
}

#[cfg(test)]
mod tests;
