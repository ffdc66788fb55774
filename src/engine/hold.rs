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
//!
//! A sign is given to a buddy or the camera: the diver faces it. Swimming turns the body side-on and
//! prone, which changes the ratio of the shoulder width to the torso length the camera sees
//! (`BodyFrame::facing`) by a large factor, while pan, zoom and roll leave it unchanged and an orbit
//! changes it slowly. The window's *turn* is the 90th over the 10th percentile of that ratio over the
//! window's frames with a pose (percentiles, for the same reason as above).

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

/// One frame: each hand's landmarks in the body frame, and the body's facing ratio.
#[derive(Debug, Clone, Copy, Default)]
struct Sample {
    hands: [Option<HandPoints>; 2],
    facing: Option<f32>,
}

fn sample(frame: &Frame) -> Sample {
    let Some(body) = body_frame(frame) else {
        return Sample::default();
    };
    Sample {
        hands: hands_in(&body, frame),
        facing: (body.facing.is_finite() && body.facing > 0.0).then_some(body.facing),
    }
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
        let mut raised: Option<(f32, usize)> = None;
        for h in 0..2 {
            let placed = recent(HOLD_FRAMES).filter_map(|s| s.hands[h]);
            let (n, y) = placed.fold((0usize, 0.0f32), |(n, y), p| (n + 1, y + p[0][1]));
            if n < MIN_HELD_FRAMES {
                continue;
            }
            let y = y / n as f32;
            if raised.is_none_or(|(best, _)| y < best) {
                raised = Some((y, h));
            }
        }
        let tip = raised.map(|(_, h)| {
            let mut at = [0.0f32; 2];
            for (a, axis) in at.iter_mut().zip(0..2) {
                scratch.clear();
                scratch.extend(recent(HOLD_FRAMES).filter_map(|s| s.hands[h].map(|p| p[INDEX_TIP][axis])));
                *a = median(scratch);
            }
            at
        });
        let hand_motion = raised.map(|(_, h)| {
            // Each fingertip relative to the wrist: the hand's own shape and orientation, whatever the
            // wrist does (and whatever the pose model's shoulders do, which would add their noise).
            let tip = |p: &HandPoints, l: usize, axis: usize| p[l][axis] - p[0][axis];
            let mut sum = 0.0;
            for l in 1..HOLD_LANDMARKS.len() {
                let mut centre = [0.0f32; 2];
                for (c, axis) in centre.iter_mut().zip(0..2) {
                    scratch.clear();
                    scratch.extend(recent(HOLD_FRAMES).filter_map(|s| s.hands[h].map(|p| tip(&p, l, axis))));
                    *c = median(scratch);
                }
                scratch.clear();
                scratch.extend(
                    recent(HOLD_FRAMES)
                        .filter_map(|s| s.hands[h])
                        .map(|p| (tip(&p, l, 0) - centre[0]).hypot(tip(&p, l, 1) - centre[1])),
                );
                sum += median(scratch);
            }
            sum / (HOLD_LANDMARKS.len() - 1) as f32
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
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::keypoints::Layout;
    use crate::keypoints::layout::pose;
    use crate::keypoints::normalise::ASPECT;

    /// A diver facing the camera (`facing` scales her shoulder width: 1 square on, small side-on), her
    /// right hand raised at `wrist` (body lengths from the shoulder midpoint, y down) with its fingers
    /// turned `angle` radians from straight up, the left hand hanging; seen through a camera that
    /// shifts her by `dx`, scales her by `k` and rolls the picture by `roll`.
    fn diver(wrist: [f32; 2], angle: f32, facing: f32, dx: f32, k: f32, roll: f32) -> Frame {
        let width = 0.12 * k;
        let (c, s) = (roll.cos(), roll.sin());
        let centre = [0.5 + dx, 0.3 * ASPECT];
        let img = |b: [f32; 2]| {
            let (x, y) = (b[0] * width, b[1] * width);
            let (x, y) = (x * c - y * s, x * s + y * c);
            [centre[0] + x, (centre[1] + y) / ASPECT, 0.0]
        };
        let mut p = vec![0.0f32; 99];
        let mut put = |l: usize, b: [f32; 2]| p[l * 3..l * 3 + 3].copy_from_slice(&img(b));
        put(pose::LEFT_SHOULDER, [0.5 * facing, 0.0]);
        put(pose::RIGHT_SHOULDER, [-0.5 * facing, 0.0]);
        put(pose::LEFT_HIP, [0.3 * facing, 1.3]);
        put(pose::RIGHT_HIP, [-0.3 * facing, 1.3]);
        let mut f = Frame::empty(Layout::Holistic);
        f.set_part(Part::Pose, &p);
        let hand = |at: [f32; 2], angle: f32| -> Vec<f32> {
            let (c, s) = (angle.cos(), angle.sin());
            (0..21)
                .flat_map(|l| {
                    // Landmark l lies along its finger, fingers fanned a little; 0 is the wrist.
                    let (len, fan) = if l == 0 {
                        (0.0, 0.0)
                    } else {
                        (0.3 + 0.05 * (l % 4) as f32, (l / 4) as f32 * 0.1 - 0.2)
                    };
                    let (u, v) = (fan * len, -len);
                    img([at[0] + u * c - v * s, at[1] + u * s + v * c])
                })
                .collect()
        };
        f.set_part(Part::RightHand, &hand(wrist, angle));
        f.set_part(Part::LeftHand, &hand([0.6, 1.5], 0.0));
        f
    }

    fn measured(frames: impl Iterator<Item = Frame>) -> Stillness {
        let mut r = HoldRing::new(60);
        for f in frames {
            r.push(&f);
        }
        r.measure()
    }

    #[test]
    fn a_held_hand_is_still_whatever_the_camera_does() {
        let s = measured((0..60).map(|i| {
            let t = i as f32 / 60.0;
            diver(
                [-0.6, 0.3],
                0.1,
                1.0,
                0.2 * t,
                1.0 + 0.8 * t,
                0.4 * (6.0 * t).sin(),
            )
        }));
        assert!(s.hand_motion.unwrap() < 1e-3, "{s:?}");
        assert!(s.turn < 1.01, "{s:?}");
        // The raised (right) hand's index tip, 0.3 along its finger turned 0.1 rad from straight up,
        // stays where it is against the body: at the shoulder line, 0.57 to the side.
        let tip = s.tip.unwrap();
        let want = [-0.6 + 0.3 * 0.1f32.sin(), 0.3 - 0.3 * 0.1f32.cos()];
        assert!(
            (tip[0] - want[0]).abs() < 1e-3 && (tip[1] - want[1]).abs() < 1e-3,
            "{tip:?} against {want:?}"
        );
    }

    #[test]
    fn a_waving_hand_moves_and_the_raised_hand_is_the_one_measured() {
        // Fingers (0.3-0.45 body lengths: a 19 cm hand) swung +-0.8 rad about the wrist at 2 Hz; the
        // hanging left hand stays still. It reads about 0.09-0.1: a third of a second holds two thirds
        // of a swing, and the medians measure the typical spread, not the extremes. That is below the
        // built-in `static_max_hold_motion` (0.15), which detection noise on held signs forces
        // (docs/arbiter.md, "Turn and hold rules, measured"): a wave about the wrist alone is not caught.
        let s = measured((0..60).map(|i| {
            let a = 0.8 * (std::f32::consts::TAU * 2.0 * i as f32 / 30.0).sin();
            diver([-0.6, 0.3], a, 1.0, 0.0, 1.0, 0.0)
        }));
        let m = s.hand_motion.unwrap();
        assert!((0.07..0.13).contains(&m), "{s:?}");
    }

    #[test]
    fn a_few_wild_frames_are_no_movement() {
        // A held hand with two frames of the last ten thrown across the picture (a left/right swap).
        let s = measured((0..60).map(|i| {
            let angle = if i % 10 == 3 || i % 10 == 7 { 2.5 } else { 0.1 };
            diver([-0.6, 0.3], angle, 1.0, 0.0, 1.0, 0.0)
        }));
        assert!(s.hand_motion.unwrap() < 1e-3, "{s:?}");
    }

    #[test]
    fn turning_side_on_is_a_turn_and_a_missing_hand_is_no_evidence() {
        let s =
            measured((0..60).map(|i| diver([-0.6, 0.3], 0.1, 1.0 - 0.85 * i as f32 / 60.0, 0.0, 1.0, 0.0)));
        assert!(s.turn > 3.0, "{s:?}");
        let mut r = HoldRing::new(60);
        for i in 0..60 {
            let mut f = diver([-0.6, 0.3], i as f32, 1.0, 0.0, 1.0, 0.0);
            f.clear_part(Part::RightHand);
            f.clear_part(Part::LeftHand);
            r.push(&f);
        }
        assert_eq!(r.measure().hand_motion, None);
        r.clear();
        assert_eq!(r.measure(), Stillness::default());
    }
}
