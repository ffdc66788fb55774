//! A kinematic diver: body proportions, the per-frame body state, and the 3-D skeleton (the 33 MediaPipe
//! Pose landmarks and two 21-point hands) it produces.
//!
//! Body frame: origin between the hips, x towards the diver's left, y down, z towards the diver's back
//! (a diver facing the camera squarely looks along -z). Metres.

use nalgebra::{UnitQuaternion, Vector3};
use rand::Rng;

use super::hand::{self, HandPose, HandShape, V3};
use crate::keypoints::layout::{HAND_LANDMARKS, POSE_LANDMARKS, hand as hl, pose as pl};

/// Which side of the body.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Side {
    Left,
    Right,
}

impl Side {
    /// Index into `[left, right]` arrays (the storage order of the layouts).
    pub fn slot(self) -> usize {
        match self {
            Side::Left => 0,
            Side::Right => 1,
        }
    }
    pub fn other(self) -> Side {
        match self {
            Side::Left => Side::Right,
            Side::Right => Side::Left,
        }
    }
    /// Sign of the body-frame x axis pointing outwards on this side.
    pub fn outward(self) -> f64 {
        match self {
            Side::Left => 1.0,
            Side::Right => -1.0,
        }
    }
}

/// How the diver holds position while signalling.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stance {
    /// Hovering mid-water, legs trailing slightly.
    Hover,
    /// Kneeling on the tank floor.
    Kneel,
}

/// What the arms do when not signalling.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IdleStyle {
    /// Arms hanging loosely in front of the hips.
    Hanging,
    /// Hands loosely together in front of the belly.
    Clasped,
    /// Left hand up at the chest holding the inflator hose, right hand low.
    Inflator,
}

/// One synthetic diver: proportions and habits that stay fixed across their clips.
#[derive(Debug, Clone, PartialEq)]
pub struct Diver {
    pub id: usize,
    pub dominant: Side,
    pub shoulder_half: f64,
    pub hip_half: f64,
    /// Hip centre to shoulder line.
    pub torso: f64,
    pub neck: f64,
    /// Head size factor (1 = average).
    pub head: f64,
    pub upper_arm: f64,
    pub forearm: f64,
    /// Hand length factor (1 = 19 cm).
    pub hand: f64,
    pub thigh: f64,
    pub shin: f64,
    /// Tempo factor of the diver's movements (1 = average).
    pub speed: f64,
    /// Size factor of the diver's movements (1 = average).
    pub amplitude: f64,
    /// How far below the textbook height the diver holds signals (m).
    pub droop: f64,
    /// Random per-diver bias of hand shapes (flexion offsets).
    pub shape_bias: [f64; 5],
    pub stance: Stance,
    pub idle: IdleStyle,
    /// Signs LEFT and RIGHT with the dominant hand (pointing across the body for the other side)
    /// instead of with the arm on the side indicated.
    pub cross_body: bool,
    /// The diver's personal version of each sign (by class index): wrist offset (m) and hand tilt
    /// (rad), so that an unseen diver signs a little differently from every diver seen in training.
    pub habits: [[f64; 6]; 11],
}

impl Diver {
    /// Draw a diver; every proportion follows one overall size factor plus individual variation.
    pub fn sample(id: usize, rng: &mut impl Rng) -> Diver {
        let size: f64 = rng.random_range(0.88..1.12);
        let k: [f64; 10] = std::array::from_fn(|_| size * rng.random_range(0.94..1.06));
        let dominant = if rng.random_bool(0.85) {
            Side::Right
        } else {
            Side::Left
        };
        let stance = if rng.random_bool(0.35) {
            Stance::Kneel
        } else {
            Stance::Hover
        };
        let idle = match rng.random_range(0..3) {
            0 => IdleStyle::Hanging,
            1 => IdleStyle::Clasped,
            _ => IdleStyle::Inflator,
        };
        Diver {
            id,
            dominant,
            shoulder_half: 0.19 * k[0],
            hip_half: 0.11 * k[1],
            torso: 0.50 * k[2],
            neck: 0.09 * k[3],
            head: k[4],
            upper_arm: 0.30 * k[5],
            forearm: 0.27 * k[6],
            hand: k[7],
            thigh: 0.44 * k[8],
            shin: 0.42 * k[9],
            speed: rng.random_range(0.8..1.25),
            amplitude: rng.random_range(0.8..1.2),
            droop: rng.random_range(0.0..0.12),
            shape_bias: std::array::from_fn(|_| rng.random_range(-0.08..0.08)),
            stance,
            idle,
            cross_body: rng.random_bool(0.3),
            habits: std::array::from_fn(|_| {
                std::array::from_fn(|i| {
                    if i < 3 {
                        rng.random_range(-0.07..0.07)
                    } else {
                        rng.random_range(-0.3..0.3)
                    }
                })
            }),
        }
    }

    pub fn shoulder(&self, breath: f64) -> V3 {
        V3::new(self.shoulder_half, -self.torso - 0.006 * breath, 0.0)
    }

    /// Reach of the arm from shoulder to wrist.
    pub fn reach(&self) -> f64 {
        self.upper_arm + self.forearm
    }
}

/// What one arm is asked to do, in the canonical arm frame: the body frame mirrored so that x points
/// outwards on that arm's side (so every gesture is written once, for "an arm", and mirrored).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmTarget {
    pub wrist: V3,
    /// Hand direction (wrist -> middle knuckle), unit.
    pub f: V3,
    /// Palm normal, unit, orthogonal to `f`.
    pub n: V3,
    pub shape: HandShape,
    /// Which way the elbow points (pole vector), canonical frame.
    pub pole: V3,
}

impl ArmTarget {
    /// Blend towards `other`; directions are re-orthonormalised.
    pub fn lerp(&self, other: &ArmTarget, w: f64) -> ArmTarget {
        let f = (self.f + (other.f - self.f) * w)
            .try_normalize(1e-9)
            .unwrap_or(other.f);
        let n0 = self.n + (other.n - self.n) * w;
        let n = (n0 - f * n0.dot(&f)).try_normalize(1e-9).unwrap_or(other.n);
        ArmTarget {
            wrist: self.wrist + (other.wrist - self.wrist) * w,
            f,
            n,
            shape: self.shape.lerp(&other.shape, w),
            pole: self.pole + (other.pole - self.pole) * w,
        }
    }
}

/// Everything that changes from frame to frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyState {
    /// `[left arm, right arm]`.
    pub arms: [ArmTarget; 2],
    /// Orientation of the body frame in the diver's world (lean, sway, swimming pitch).
    pub root_rot: UnitQuaternion<f64>,
    /// Position of the hip centre in the diver's world (drift, swimming).
    pub root_pos: V3,
    /// Breathing phase, -1..1 (shoulders rise on inhalation).
    pub breath: f64,
    /// Thigh swing of the fin kick (radians).
    pub kick: f64,
    /// Head yaw (radians).
    pub head_yaw: f64,
}

/// A posed skeleton in the diver's world.
#[derive(Debug, Clone, PartialEq)]
pub struct Skeleton {
    pub pose: [V3; POSE_LANDMARKS],
    /// `[left, right]`.
    pub hands: [[V3; HAND_LANDMARKS]; 2],
}

/// Shoulder -> elbow -> wrist by two-bone IK; a wrist out of reach is pulled back onto the sphere.
fn solve_arm(shoulder: V3, target: V3, upper: f64, fore: f64, pole: V3) -> (V3, V3) {
    let to = target - shoulder;
    let max = (upper + fore) * 0.995;
    let min = (upper - fore).abs() + 0.02;
    let dir = to.try_normalize(1e-9).unwrap_or(V3::new(0.0, 1.0, 0.0));
    let d = to.norm().clamp(min, max);
    let wrist = shoulder + dir * d;
    let along = (upper * upper - fore * fore + d * d) / (2.0 * d);
    let h = (upper * upper - along * along).max(0.0).sqrt();
    let p = pole - dir * pole.dot(&dir);
    let p = p.try_normalize(1e-9).unwrap_or(V3::new(0.0, 0.0, 1.0));
    (shoulder + dir * along + p * h, wrist)
}

/// Face landmarks relative to the head centre (x left, y down, z back), for a head of size 1.
const FACE: [(usize, [f64; 3]); 11] = [
    (pl::NOSE, [0.0, 0.02, -0.105]),
    (pl::LEFT_EYE_INNER, [0.015, -0.015, -0.092]),
    (pl::LEFT_EYE, [0.032, -0.017, -0.088]),
    (pl::LEFT_EYE_OUTER, [0.046, -0.016, -0.078]),
    (pl::RIGHT_EYE_INNER, [-0.015, -0.015, -0.092]),
    (pl::RIGHT_EYE, [-0.032, -0.017, -0.088]),
    (pl::RIGHT_EYE_OUTER, [-0.046, -0.016, -0.078]),
    (pl::LEFT_EAR, [0.075, 0.0, -0.005]),
    (pl::RIGHT_EAR, [-0.075, 0.0, -0.005]),
    (pl::MOUTH_LEFT, [0.025, 0.05, -0.088]),
    (pl::MOUTH_RIGHT, [-0.025, 0.05, -0.088]),
];

/// Pose the diver.
pub fn skeleton(diver: &Diver, state: &BodyState) -> Skeleton {
    let mut pose = [V3::zeros(); POSE_LANDMARKS];
    let mut hands = [[V3::zeros(); HAND_LANDMARKS]; 2];

    let shoulder_c = diver.shoulder(state.breath);
    let head_c = V3::new(0.0, shoulder_c.y - diver.neck - 0.11 * diver.head, -0.01);
    let head_rot = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), state.head_yaw);
    for (i, off) in FACE {
        pose[i] = head_c + head_rot * (V3::from(off) * diver.head);
    }

    for side in [Side::Left, Side::Right] {
        let s = side.outward();
        let mirror = |v: V3| V3::new(v.x * s, v.y, v.z);
        let t = &state.arms[side.slot()];
        let (elbow, wrist) = solve_arm(shoulder_c, t.wrist, diver.upper_arm, diver.forearm, t.pole);
        let hp = HandPose {
            wrist,
            f: t.f,
            n: t.n,
        };
        let pts = hand::landmarks(&hp, &t.shape, diver.hand);
        let (sh, el, wr, pinky, index, thumb) = match side {
            Side::Left => (
                pl::LEFT_SHOULDER,
                pl::LEFT_ELBOW,
                pl::LEFT_WRIST,
                pl::LEFT_PINKY,
                pl::LEFT_INDEX,
                pl::LEFT_THUMB,
            ),
            Side::Right => (
                pl::RIGHT_SHOULDER,
                pl::RIGHT_ELBOW,
                pl::RIGHT_WRIST,
                pl::RIGHT_PINKY,
                pl::RIGHT_INDEX,
                pl::RIGHT_THUMB,
            ),
        };
        pose[sh] = mirror(shoulder_c);
        pose[el] = mirror(elbow);
        pose[wr] = mirror(wrist);
        // BlazePose's hand points: pinky and index knuckles, and the thumb's second joint.
        pose[pinky] = mirror(pts[hl::PINKY_MCP]);
        pose[index] = mirror((pts[hl::INDEX_MCP] + pts[hl::INDEX_PIP]) * 0.5);
        pose[thumb] = mirror(pts[hl::THUMB_IP]);
        for (dst, p) in hands[side.slot()].iter_mut().zip(pts.iter()) {
            *dst = mirror(*p);
        }

        let (hip, knee, ankle, heel, foot) = match side {
            Side::Left => (
                pl::LEFT_HIP,
                pl::LEFT_KNEE,
                pl::LEFT_ANKLE,
                pl::LEFT_HEEL,
                pl::LEFT_FOOT_INDEX,
            ),
            Side::Right => (
                pl::RIGHT_HIP,
                pl::RIGHT_KNEE,
                pl::RIGHT_ANKLE,
                pl::RIGHT_HEEL,
                pl::RIGHT_FOOT_INDEX,
            ),
        };
        let h = V3::new(diver.hip_half * s, 0.0, 0.0);
        // Flutter kick: the legs swing in antiphase.
        let swing = state.kick * s;
        let rot = |v: V3, a: f64| {
            let q = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), a);
            q * v
        };
        let (thigh_dir, shin_dir) = match diver.stance {
            Stance::Hover => (
                V3::new(0.0, 1.0, 0.18).normalize(),
                V3::new(0.0, 1.0, 0.45).normalize(),
            ),
            Stance::Kneel => (
                V3::new(0.02 * s, 0.55, -0.83).normalize(),
                V3::new(0.0, 0.12, 1.0).normalize(),
            ),
        };
        let k = h + rot(thigh_dir, swing) * diver.thigh;
        let a = k + rot(shin_dir, swing * 1.5) * diver.shin;
        pose[hip] = h;
        pose[knee] = k;
        pose[ankle] = a;
        pose[heel] = a + rot(V3::new(0.0, 0.03, 0.05), swing * 1.5);
        pose[foot] = a + rot(V3::new(0.0, 0.16, -0.06), swing * 2.0);
    }

    let place = |p: V3| state.root_rot * p + state.root_pos;
    for p in pose.iter_mut() {
        *p = place(*p);
    }
    for hand in hands.iter_mut() {
        for p in hand.iter_mut() {
            *p = place(*p);
        }
    }
    Skeleton { pose, hands }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn rest(d: &Diver) -> BodyState {
        let arm = ArmTarget {
            wrist: V3::new(0.25, -0.1, -0.1),
            f: V3::new(0.0, 1.0, 0.0),
            n: V3::new(-1.0, 0.0, 0.0),
            shape: HandShape::RELAXED,
            pole: V3::new(0.3, 1.0, 0.3),
        };
        let _ = d;
        BodyState {
            arms: [arm, arm],
            root_rot: UnitQuaternion::identity(),
            root_pos: V3::zeros(),
            breath: 0.0,
            kick: 0.0,
            head_yaw: 0.0,
        }
    }

    #[test]
    fn bones_keep_their_lengths_and_sides() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let d = Diver::sample(0, &mut rng);
        let s = skeleton(&d, &rest(&d));
        let upper = (s.pose[pl::LEFT_ELBOW] - s.pose[pl::LEFT_SHOULDER]).norm();
        let fore = (s.pose[pl::RIGHT_WRIST] - s.pose[pl::RIGHT_ELBOW]).norm();
        assert!((upper - d.upper_arm).abs() < 1e-6);
        assert!((fore - d.forearm).abs() < 1e-6);
        // The diver's left is +x; hands sit on their own side; the head is above the shoulders.
        assert!(s.pose[pl::LEFT_SHOULDER].x > 0.0 && s.pose[pl::RIGHT_SHOULDER].x < 0.0);
        assert!(s.hands[0][hl::WRIST].x > 0.0 && s.hands[1][hl::WRIST].x < 0.0);
        assert!(s.pose[pl::NOSE].y < s.pose[pl::LEFT_SHOULDER].y);
        assert_eq!(s.pose[pl::LEFT_WRIST], s.hands[0][hl::WRIST]);
    }

    /// On the synthetic divers (random sizes, facing the camera or turned away) the scale is the
    /// reference diver's apparent size (`keypoints::diver`) within the spread of body sizes.
    #[test]
    fn synthetic_divers_read_at_their_distance() {
        use crate::keypoints::diver::{REFERENCE_SIZE_M, SHOULDER_WIDTH_M};
        use crate::keypoints::normalise::ASPECT;
        use crate::keypoints::{Frame, Layout, Part};
        use crate::synth::camera::{View, render};
        use nalgebra::{UnitQuaternion, Vector3};

        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let arm = ArmTarget {
            wrist: V3::new(0.25, -0.1, -0.1),
            f: V3::new(0.0, 1.0, 0.0),
            n: V3::new(-1.0, 0.0, 0.0),
            shape: HandShape::RELAXED,
            pole: V3::new(0.3, 1.0, 0.3),
        };
        for id in 0..20 {
            let d = Diver::sample(id, &mut rng);
            let size = d.shoulder_half * 2.0 / SHOULDER_WIDTH_M;
            for (distance, yaw) in [(1.2, 0.0), (2.0, 0.0), (3.0, 0.0), (1.5, 1.2), (2.5, -1.4)] {
                let fx = 0.75;
                let rot = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), yaw);
                let chest = V3::new(0.0, -0.75 * d.torso, 0.0);
                let view = View {
                    fx,
                    fy: fx / f64::from(ASPECT),
                    rot,
                    trans: V3::new(0.0, 0.0, distance) - rot * chest,
                    wobble: [0.0; 4],
                    distance,
                };
                let state = BodyState {
                    arms: [arm, arm],
                    root_rot: UnitQuaternion::identity(),
                    root_pos: V3::zeros(),
                    breath: 0.0,
                    kick: 0.0,
                    head_yaw: 0.0,
                };
                let r = render(&view, &skeleton(&d, &state), 0.0);
                let values: Vec<f32> = r.pose.iter().flatten().map(|v| *v as f32).collect();
                let mut f = Frame::empty(Layout::Holistic);
                f.set_part(Part::Pose, &values);
                let got = f.body_scale().expect("the shoulders are in view");
                // The reference diver at this distance, one metre at one metre in sqrt-area units.
                let want = REFERENCE_SIZE_M * fx / f64::from(ASPECT).sqrt() / distance;
                let ratio = got / want;
                assert!(
                    (0.85..=1.2).contains(&ratio),
                    "diver {id} (size {size:.2}) at {distance} m, yaw {yaw}: scale {got:.3}, want {want:.3}"
                );
            }
        }
    }
}
