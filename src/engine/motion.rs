//! Body-centred arm motion over the window: how far the diver's wrists move relative to her own body.
//!
//! A dynamic sign is a movement of the hand or arm against the body. Camera motion (pan, zoom, roll,
//! shake, an orbit around the diver) and the diver drifting or turning in the water move the whole body
//! in the picture instead; measured in the body's own frame, that motion cancels. Each frame with a pose
//! places both wrists in a frame centred on the shoulder midpoint, turned so that the body's "down"
//! (shoulders to hips) is its y axis and scaled by a body length that turning away does not shorten (the
//! larger of the shoulder width and the torso length in shoulder widths, as `Frame::body_scale` reads
//! distance). The window's motion is the larger of the two wrists' spread (root mean square distance
//! from their mean position) over the frames that placed them, in body lengths.
//!
//! A wrist is the hand model's wrist landmark, in frames where that hand was detected: the pose model
//! places wrists it cannot see by guesswork (an arm out of the picture or behind the body), and its
//! guesses jitter by more than a still arm moves. Frames without a pose or without the hand carry no
//! evidence and are skipped, so padding and detection gaps never read as movement, and a wrist placed
//! in fewer than [`MIN_PLACED`] frames of the window counts as still.

use crate::keypoints::layout::pose;
use crate::keypoints::normalise::ASPECT;
use crate::keypoints::{Frame, Part};

/// Mean torso length over mean shoulder width of an adult diver (`keypoints::diver`'s 0.50 m / 0.38 m):
/// a torso length in shoulder widths.
const TORSO_IN_SHOULDERS: f32 = 0.38 / 0.50;
/// Body lengths below this (image widths) are degenerate detections.
const MIN_SCALE: f32 = 1e-3;
/// Fewest frames of the window a wrist must be placed in for its spread to mean anything (a quarter
/// second at 30 FPS).
pub const MIN_PLACED: usize = 8;

/// The two wrists in the body frame of one frame (`None`: no pose, or the wrist lies outside the image).
pub type Wrists = [Option<[f32; 2]>; 2];

/// One frame's body frame (module docs): origin the shoulder midpoint, "down" shoulders to hips, in body
/// lengths. Points are image coordinates with y scaled by [`ASPECT`] (square units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyFrame {
    origin: [f32; 2],
    /// Unit "down" vector in the image.
    down: [f32; 2],
    /// Body length (image widths).
    scale: f32,
    /// Shoulder width over the torso length in shoulder widths: 1 facing the camera upright; it falls as
    /// the diver turns side-on (shoulders foreshortened) and rises as she pitches towards or away from
    /// the camera (torso foreshortened). Camera pan, zoom and roll leave it unchanged.
    pub facing: f32,
}

impl BodyFrame {
    /// `p` (image x, y * ASPECT) in this body frame, in body lengths.
    pub fn place(&self, p: [f32; 2]) -> [f32; 2] {
        let (dx, dy) = (self.down[0], self.down[1]);
        let (x, y) = (p[0] - self.origin[0], p[1] - self.origin[1]);
        // Rotate so that `down` becomes +y: y' = p . d, x' = p . (d turned back a quarter).
        [(x * dy - y * dx) / self.scale, (x * dx + y * dy) / self.scale]
    }
}

/// The body frame of `frame`; `None` without a usable pose (a shoulder or hip missing, or degenerate).
pub fn body_frame(frame: &Frame) -> Option<BodyFrame> {
    let at = |l: usize| {
        frame
            .landmark(Part::Pose, l)
            .filter(|p| p[0].is_finite() && p[1].is_finite())
            .map(|p| [p[0], p[1] * ASPECT])
    };
    let (ls, rs) = (at(pose::LEFT_SHOULDER)?, at(pose::RIGHT_SHOULDER)?);
    let (lh, rh) = (at(pose::LEFT_HIP)?, at(pose::RIGHT_HIP)?);
    let mid = |a: [f32; 2], b: [f32; 2]| [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0];
    let (shoulders, hips) = (mid(ls, rs), mid(lh, rh));
    let across = [ls[0] - rs[0], ls[1] - rs[1]];
    let torso = [hips[0] - shoulders[0], hips[1] - shoulders[1]];
    // "Down" from both cues: the shoulder line turned a quarter (sign chosen to agree with the torso),
    // plus the torso itself, each weighted by its length, so that either alone still orients the frame.
    let mut perp = [-across[1], across[0]];
    if perp[0] * torso[0] + perp[1] * torso[1] < 0.0 {
        perp = [-perp[0], -perp[1]];
    }
    let down = [perp[0] + torso[0], perp[1] + torso[1]];
    let down_len = down[0].hypot(down[1]);
    let width = across[0].hypot(across[1]);
    let torso_len = torso[0].hypot(torso[1]) * TORSO_IN_SHOULDERS;
    let scale = width.max(torso_len);
    if !(scale.is_finite() && scale >= MIN_SCALE && down_len.is_finite() && down_len >= MIN_SCALE) {
        return None;
    }
    Some(BodyFrame {
        origin: shoulders,
        down: [down[0] / down_len, down[1] / down_len],
        scale,
        facing: width / torso_len.max(MIN_SCALE),
    })
}

/// Landmark `l` of a detected hand in image coordinates (y scaled by [`ASPECT`]); `None` when the hand
/// was not detected or the landmark lies outside the image (a guess, not a detection).
pub fn hand_point(frame: &Frame, hand: Part, l: usize) -> Option<[f32; 2]> {
    frame
        .landmark(hand, l)
        .filter(|p| (0.0..=1.0).contains(&p[0]) && (0.0..=1.0).contains(&p[1]))
        .map(|p| [p[0], p[1] * ASPECT])
}

/// Both wrists of `frame` in its body frame (module docs); `None` without a usable pose.
pub fn body_wrists(frame: &Frame) -> Option<Wrists> {
    let body = body_frame(frame)?;
    Some([Part::LeftHand, Part::RightHand].map(|h| hand_point(frame, h, 0).map(|p| body.place(p))))
}

/// The wrists of the window's frames, oldest first, beside the window's frame ring (same capacity, same
/// resets). Pushing never allocates.
#[derive(Debug, Clone)]
pub struct MotionRing {
    slots: Vec<Option<Wrists>>,
    head: usize,
    filled: usize,
}

impl MotionRing {
    pub fn new(len: usize) -> MotionRing {
        MotionRing {
            slots: vec![None; len.max(1)],
            head: 0,
            filled: 0,
        }
    }

    pub fn clear(&mut self) {
        self.head = 0;
        self.filled = 0;
    }

    pub fn push(&mut self, wrists: Option<Wrists>) {
        self.slots[self.head] = wrists;
        self.head = (self.head + 1) % self.slots.len();
        self.filled = (self.filled + 1).min(self.slots.len());
    }

    /// The window's body-centred wrist motion in body lengths (module docs); 0 when no wrist was placed
    /// in [`MIN_PLACED`] frames.
    pub fn energy(&self) -> f32 {
        (0..2).map(|w| self.spread(w)).fold(0.0, f32::max)
    }

    fn spread(&self, wrist: usize) -> f32 {
        let points = || {
            self.slots
                .iter()
                .take(self.filled)
                .filter_map(move |s| s.and_then(|s| s[wrist]))
        };
        let n = points().count();
        if n < MIN_PLACED {
            return 0.0;
        }
        let (sx, sy) = points().fold((0.0f64, 0.0f64), |(x, y), p| (x + p[0] as f64, y + p[1] as f64));
        let (mx, my) = (sx / n as f64, sy / n as f64);
        let ss: f64 = points()
            .map(|p| (p[0] as f64 - mx).powi(2) + (p[1] as f64 - my).powi(2))
            .sum();
        (ss / n as f64).sqrt() as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::keypoints::Layout;

    /// A standing diver in image coordinates, wrists at `(lw, rw)` in body lengths from the shoulder
    /// midpoint (x to the diver's left, y down), seen through a camera that moves her by `(dx, dy)`,
    /// scales her by `k` and rolls the picture by `roll` radians about her shoulder midpoint.
    fn diver(lw: [f32; 2], rw: [f32; 2], dx: f32, dy: f32, k: f32, roll: f32) -> Frame {
        let mut pose = vec![0.0f32; 99];
        let width = 0.12 * k;
        let (c, s) = (roll.cos(), roll.sin());
        let centre = [0.5 + dx, 0.3 * ASPECT + dy];
        let mut put = |l: usize, body: [f32; 2]| {
            let (x, y) = (body[0] * width, body[1] * width);
            let (x, y) = (x * c - y * s, x * s + y * c);
            pose[l * 3] = centre[0] + x;
            pose[l * 3 + 1] = (centre[1] + y) / ASPECT;
        };
        put(pose::LEFT_SHOULDER, [0.5, 0.0]);
        put(pose::RIGHT_SHOULDER, [-0.5, 0.0]);
        put(pose::LEFT_HIP, [0.3, 1.3]);
        put(pose::RIGHT_HIP, [-0.3, 1.3]);
        put(pose::LEFT_WRIST, lw);
        put(pose::RIGHT_WRIST, rw);
        let mut f = Frame::empty(Layout::Holistic);
        // Each hand: its wrist where the pose puts it, the rest of the hand beside it.
        for (part, l) in [
            (Part::LeftHand, pose::LEFT_WRIST),
            (Part::RightHand, pose::RIGHT_WRIST),
        ] {
            let at = [pose[l * 3], pose[l * 3 + 1], 0.0];
            let hand: Vec<f32> = (0..21)
                .flat_map(|k| [at[0] + 0.001 * k as f32, at[1], at[2]])
                .collect();
            f.set_part(part, &hand);
        }
        f.set_part(Part::Pose, &pose);
        f
    }

    fn energy(frames: impl Iterator<Item = Frame>) -> f32 {
        let mut r = MotionRing::new(60);
        for f in frames {
            r.push(body_wrists(&f));
        }
        r.energy()
    }

    #[test]
    fn camera_motion_of_a_still_diver_is_no_motion() {
        let still = ([0.2, 0.8], [-0.2, 0.8]);
        let e = energy((0..60).map(|i| {
            let t = i as f32 / 60.0;
            // Pan, zoom, roll and shake at once.
            let shake = ((i * 7919) % 13) as f32 / 13.0 - 0.5;
            diver(
                still.0,
                still.1,
                0.2 * t + 0.01 * shake,
                -0.05 * t,
                1.0 + 0.8 * t,
                0.5 * (6.0 * t).sin() + 0.05 * shake,
            )
        }));
        assert!(e < 1e-4, "camera motion read as arm motion: {e}");
    }

    #[test]
    fn an_arm_sweep_is_motion_whatever_the_camera_does() {
        let e = energy((0..60).map(|i| {
            let a = (i as f32 / 60.0 * std::f32::consts::TAU).sin();
            diver([1.0 + 0.6 * a, 0.0], [-0.2, 0.8], 0.0, 0.0, 1.0, 0.3)
        }));
        // A sine of amplitude 0.6 has an RMS spread of 0.6 / sqrt 2.
        assert!((e - 0.6 / 2f32.sqrt()).abs() < 0.02, "{e}");
    }

    #[test]
    fn frames_without_a_pose_and_wrists_outside_the_picture_are_no_evidence() {
        let mut r = MotionRing::new(20);
        for i in 0..20 {
            // A still diver between empty frames (padding, detection gaps).
            if i % 2 == 0 {
                r.push(body_wrists(&diver([0.2, 0.8], [-0.2, 0.8], 0.0, 0.0, 1.0, 0.0)));
            } else {
                r.push(body_wrists(&Frame::empty(Layout::Holistic)));
            }
        }
        assert!(r.energy() < 1e-5, "{}", r.energy());
        // A wrist below the picture, jumping about, counts for nothing; so does a pose wrist without its
        // hand (the pose model's guess), and a wrist placed in too few frames.
        let mut r = MotionRing::new(20);
        for i in 0..20 {
            let y = if i % 2 == 0 { 40.0 } else { 60.0 };
            r.push(body_wrists(&diver([0.2, y], [-0.2, 0.8], 0.0, 0.0, 1.0, 0.0)));
        }
        assert!(r.energy() < 1e-5, "{}", r.energy());
        let mut r = MotionRing::new(20);
        for i in 0..20 {
            let mut f = diver([0.2 + 0.5 * (i % 2) as f32, 0.8], [-0.2, 0.8], 0.0, 0.0, 1.0, 0.0);
            f.clear_part(Part::LeftHand);
            r.push(body_wrists(&f));
        }
        assert!(r.energy() < 1e-5, "{}", r.energy());
        let mut r = MotionRing::new(20);
        for i in 0..MIN_PLACED - 1 {
            r.push(body_wrists(&diver(
                [0.2 + 0.5 * (i % 2) as f32, 0.8],
                [-0.2, 0.8],
                0.0,
                0.0,
                1.0,
                0.0,
            )));
        }
        assert_eq!(r.energy(), 0.0);
        r.clear();
        assert_eq!(r.energy(), 0.0);
    }
}
