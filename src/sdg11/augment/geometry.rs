//! What changes between cameras and divers, as changes of image-coordinate keypoints: the mirror image
//! (the other hand), the view (camera roll, distance, position in the picture, foreshortening), the
//! diver's build (shoulder width, arm segments, hand size) and detector noise on the scale of each part.
//!
//! Everything works on MediaPipe's image coordinates, before normalisation, so the normaliser sees the
//! changed frames as it would see another camera's. Distances are measured with y scaled by
//! [`ASPECT`] (x is a share of the image width, y of its height), so a rotation is a rotation of the
//! picture and not a shear. Only detected parts are touched; a missing part stays missing.

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::gesture::Gesture;
use crate::keypoints::layout::{hand, pose};
use crate::keypoints::normalise::ASPECT;
use crate::keypoints::{Frame, Part};

/// The label of a sign seen in a mirror, or `None` where the mirror image is no sign of the set.
///
/// SDG11 does not say which hand makes a sign: ASCEND, DESCEND, OKAY, STOP, LEVEL, ME, YOU, FOLLOW_ME
/// and BUDDY_UP made with the other hand are the same sign, and a left-handed diver makes them so.
/// LEFT and RIGHT name a direction, which the mirror turns round: a diver sweeping to their left
/// becomes a diver sweeping to their right. `None` (idle) stays idle.
pub fn mirror_label(g: Gesture) -> Option<Gesture> {
    Some(match g {
        Gesture::Left => Gesture::Right,
        Gesture::Right => Gesture::Left,
        other => other,
    })
}

/// A point in isotropic coordinates: x, y in image widths, z as MediaPipe gives it (on the scale of x).
pub(super) type P3 = [f32; 3];

pub(super) fn get(v: &[f32], l: usize) -> P3 {
    [v[l * 3], v[l * 3 + 1] * ASPECT, v[l * 3 + 2]]
}

pub(super) fn put(v: &mut [f32], l: usize, p: P3) {
    v[l * 3] = p[0];
    v[l * 3 + 1] = p[1] / ASPECT;
    v[l * 3 + 2] = p[2];
}

pub(super) fn sub(a: P3, b: P3) -> P3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub(super) fn add(a: P3, b: P3) -> P3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

fn lerp_from(origin: P3, p: P3, k: f32) -> P3 {
    add(origin, sub(p, origin).map(|d| d * k))
}

fn norm(a: P3) -> f32 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

/// One camera's view of the diver, relative to the recorded one: the picture scaled by `scale` (the
/// diver nearer or further), stretched by `stretch` along the diver's horizontal (foreshortening of a
/// diver turned away, or another lens), rolled by `roll` radians, all about `centre`, then moved by
/// `shift` (shares of the image width and height).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    pub centre: [f32; 2],
    pub scale: f32,
    pub stretch: f32,
    pub roll: f32,
    pub shift: [f32; 2],
}

impl View {
    /// Apply to every present part. z scales with the picture (it is on the scale of x) and does not
    /// turn with a roll about the camera axis.
    pub fn apply(&self, f: &mut Frame) {
        let (sin, cos) = self.roll.sin_cos();
        let (sx, sy) = (self.scale * self.stretch, self.scale / self.stretch);
        let c = [self.centre[0], self.centre[1] * ASPECT];
        for &part in f.layout().parts() {
            let Some(v) = f.part(part) else { continue };
            let mut v = v.to_vec();
            for l in 0..v.len() / 3 {
                let p = get(&v, l);
                let (dx, dy) = ((p[0] - c[0]) * sx, (p[1] - c[1]) * sy);
                let q = [
                    c[0] + cos * dx - sin * dy + self.shift[0],
                    c[1] + sin * dx + cos * dy + self.shift[1] * ASPECT,
                    p[2] * self.scale,
                ];
                put(&mut v, l, q);
            }
            f.set_part(part, &v);
        }
    }
}

/// Where the diver is in a clip: the mean of the detected pose landmarks, else of the hand landmarks,
/// else the image centre.
pub fn clip_centre(frames: &[Frame]) -> [f32; 2] {
    for parts in [&[Part::Pose][..], &[Part::LeftHand, Part::RightHand][..]] {
        let (mut sx, mut sy, mut n) = (0f64, 0f64, 0usize);
        for f in frames {
            for &part in parts {
                if let Some(v) = f.part(part) {
                    for p in v.chunks_exact(3) {
                        sx += p[0] as f64;
                        sy += p[1] as f64;
                        n += 1;
                    }
                }
            }
        }
        if n > 0 {
            return [(sx / n as f64) as f32, (sy / n as f64) as f32];
        }
    }
    [0.5, 0.5]
}

/// Ranges a [`View`] is drawn from, once per clip.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ViewRange {
    /// Camera roll, uniform in +-this many degrees.
    pub max_roll_deg: f32,
    /// Scale, log-uniform in this range.
    pub scale: (f32, f32),
    /// Stretch along the diver's horizontal, log-uniform in 1/(1 + s) .. 1 + s.
    pub max_stretch: f32,
    /// Move in the picture, uniform in +-this share of the image width (x) and height (y).
    pub max_shift: f32,
}

fn log_uniform(rng: &mut impl Rng, (lo, hi): (f32, f32)) -> f32 {
    if lo > 0.0 && lo < hi {
        rng.random_range(lo.ln()..hi.ln()).exp()
    } else {
        lo.max(f32::MIN_POSITIVE)
    }
}

pub(super) fn symmetric(rng: &mut impl Rng, max: f32) -> f32 {
    if max > 0.0 {
        rng.random_range(-max..max)
    } else {
        0.0
    }
}

impl ViewRange {
    pub fn sample(&self, frames: &[Frame], rng: &mut impl Rng) -> View {
        let stretch = 1.0 + self.max_stretch.max(0.0);
        View {
            centre: clip_centre(frames),
            scale: log_uniform(rng, self.scale),
            stretch: log_uniform(rng, (1.0 / stretch, stretch)),
            roll: symmetric(rng, self.max_roll_deg).to_radians(),
            shift: [symmetric(rng, self.max_shift), symmetric(rng, self.max_shift)],
        }
    }
}

/// A diver's build relative to the recorded one: factors on the shoulder width, the upper arms, the
/// forearms and the hands (the same on both sides).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Build {
    pub shoulders: f32,
    pub upper_arm: f32,
    pub forearm: f32,
    pub hand: f32,
}

/// The pose landmarks of one arm: shoulder, elbow, wrist, and the knuckles BlazePose puts on the hand.
pub(super) struct Arm {
    pub(super) shoulder: usize,
    pub(super) elbow: usize,
    pub(super) wrist: usize,
    pub(super) knuckles: [usize; 3],
    pub(super) hand: Part,
}

pub(super) const ARMS: [Arm; 2] = [
    Arm {
        shoulder: pose::LEFT_SHOULDER,
        elbow: pose::LEFT_ELBOW,
        wrist: pose::LEFT_WRIST,
        knuckles: [pose::LEFT_PINKY, pose::LEFT_INDEX, pose::LEFT_THUMB],
        hand: Part::LeftHand,
    },
    Arm {
        shoulder: pose::RIGHT_SHOULDER,
        elbow: pose::RIGHT_ELBOW,
        wrist: pose::RIGHT_WRIST,
        knuckles: [pose::RIGHT_PINKY, pose::RIGHT_INDEX, pose::RIGHT_THUMB],
        hand: Part::RightHand,
    },
];

impl Build {
    /// Rebuild the arms outwards from the shoulder midpoint: each shoulder moves along the shoulder line,
    /// each segment is scaled along its own direction and whatever hangs below it follows, the hand
    /// (the pose's knuckles and the hand landmarks) is scaled about its wrist and carried to where the
    /// wrist went. Without a pose only the hands' size changes.
    pub fn apply(&self, f: &mut Frame) {
        let mut carried = [[0f32; 3]; 2];
        if let Some(p) = f.part(Part::Pose) {
            let mut v = p.to_vec();
            let mid = lerp_from(get(&v, pose::LEFT_SHOULDER), get(&v, pose::RIGHT_SHOULDER), 0.5);
            for (arm, moved) in ARMS.iter().zip(carried.iter_mut()) {
                let shoulder = get(&v, arm.shoulder);
                let new_shoulder = lerp_from(mid, shoulder, self.shoulders);
                let d0 = sub(new_shoulder, shoulder);
                let elbow = add(get(&v, arm.elbow), d0);
                let new_elbow = lerp_from(new_shoulder, elbow, self.upper_arm);
                let d1 = add(d0, sub(new_elbow, elbow));
                let wrist = add(get(&v, arm.wrist), d1);
                let new_wrist = lerp_from(new_elbow, wrist, self.forearm);
                let d2 = add(d1, sub(new_wrist, wrist));
                for k in arm.knuckles {
                    let knuckle = add(get(&v, k), d2);
                    put(&mut v, k, lerp_from(new_wrist, knuckle, self.hand));
                }
                put(&mut v, arm.shoulder, new_shoulder);
                put(&mut v, arm.elbow, new_elbow);
                put(&mut v, arm.wrist, new_wrist);
                *moved = d2;
            }
            f.set_part(Part::Pose, &v);
        }
        for (arm, moved) in ARMS.iter().zip(carried) {
            let Some(h) = f.part(arm.hand) else { continue };
            let mut v = h.to_vec();
            // Hand z is relative to its own wrist: the hand is carried in the picture, not in depth.
            let wrist = get(&v, hand::WRIST);
            let new_wrist = [wrist[0] + moved[0], wrist[1] + moved[1], wrist[2]];
            for l in 0..v.len() / 3 {
                let p = add(get(&v, l), sub(new_wrist, wrist));
                put(&mut v, l, lerp_from(new_wrist, p, self.hand));
            }
            f.set_part(arm.hand, &v);
        }
    }
}

/// Ranges a [`Build`] is drawn from, once per clip: each factor uniform in 1 +- `max_change`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BuildRange {
    pub max_change: f32,
}

impl BuildRange {
    pub fn sample(&self, rng: &mut impl Rng) -> Build {
        let m = self.max_change.clamp(0.0, 0.9);
        let mut k = || 1.0 + symmetric(rng, m);
        Build {
            shoulders: k(),
            upper_arm: k(),
            forearm: k(),
            hand: k(),
        }
    }
}

/// The size a part's detection noise is measured against: the shoulder width for the pose, the palm
/// length (wrist to middle knuckle) for a hand.
fn part_size(part: Part, v: &[f32]) -> f32 {
    match part {
        Part::Pose => {
            let d = sub(get(v, pose::LEFT_SHOULDER), get(v, pose::RIGHT_SHOULDER));
            (d[0] * d[0] + d[1] * d[1]).sqrt()
        }
        Part::LeftHand | Part::RightHand => norm(sub(get(v, hand::MIDDLE_MCP), get(v, hand::WRIST))),
    }
}

/// Gaussian noise on every present landmark with a deviation of `share` of its part's size, equal in
/// x, y and z (in isotropic units): a far diver's small hand gets small noise, as a detector gives it.
pub fn jitter_relative(f: &mut Frame, share: f32, rng: &mut impl Rng) {
    for &part in f.layout().parts() {
        let Some(v) = f.part(part) else { continue };
        let sigma = share * part_size(part, v);
        if !(sigma.is_finite() && sigma > 0.0) {
            continue;
        }
        let mut v = v.to_vec();
        for l in 0..v.len() / 3 {
            let p = get(&v, l);
            let mut n = || sigma * <StandardNormal as Distribution<f32>>::sample(&StandardNormal, rng);
            put(&mut v, l, [p[0] + n(), p[1] + n(), p[2] + n()]);
        }
        f.set_part(part, &v);
    }
}

#[cfg(test)]
mod tests;
