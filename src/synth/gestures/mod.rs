//! The eleven SDG11 signals (and idling / swimming) as arm targets over time.
//!
//! Every target is written for one arm in the canonical arm frame (body frame mirrored so x points
//! outwards on that arm's side): a gesture is defined once and performed by either arm. The definitions
//! are documented in docs/synthetic-divers.md. The classic performance of every sign is written here;
//! the other forms of the performance families are in `forms`.

mod forms;

use std::f64::consts::{PI, TAU};

use nalgebra::{Rotation3, Vector3};
use rand::Rng;
use rand_distr::StandardNormal;

use super::body::{ArmTarget, Diver, IdleStyle, Side};
use super::hand::{HandShape, V3};
use super::variants::{Form, Performance};
use crate::gesture::Gesture;

/// How one clip's performance differs from the textbook: tempo, size, height, hand tilt, sloppiness.
#[derive(Debug, Clone, PartialEq)]
pub struct Style {
    /// Tempo (1 = average); includes the diver's own tempo.
    pub speed: f64,
    /// Movement size (1 = average); includes the diver's own.
    pub amp: f64,
    /// How much lower than the textbook the signalling hand is held (m, + = lower).
    pub height: f64,
    /// How far forward the hand is held (factor on the textbook distance).
    pub reach: f64,
    /// Small rotation of the signalling hand (roll, pitch, yaw, radians).
    pub tilt: [f64; 3],
    /// Flexion offsets of the signalling hand.
    pub shape_noise: [f64; 5],
    /// Period of the repeated movement of a dynamic sign (s, before the tempo factor).
    pub period: f64,
    /// Sideways offset of the signalling hand (m, + = outwards).
    pub side: f64,
    /// Alternative form where the sign has one (pointing instead of flat hand for LEFT/RIGHT, vertical
    /// instead of forward pumping for BUDDY_UP).
    pub variant: bool,
    /// Phases and rates of the slow wander of held hands and idle arms.
    pub wander: [f64; 6],
    /// Forward lean of the body (radians).
    pub lean: f64,
    /// The off hand goes up to the mask (clearing it, equalising) from `.0` for `.1` seconds into the
    /// span: movement that is not a sign.
    pub fidget: Option<(f64, f64)>,
    /// The form and modifiers of a performance family; `None` is the classic performance (the sign's
    /// original form, with `variant` choosing between the two forms LEFT / RIGHT and BUDDY_UP have).
    pub perf: Option<Performance>,
}

fn normal(rng: &mut impl Rng) -> f64 {
    rng.sample::<f64, _>(StandardNormal)
}

impl Style {
    pub fn sample(diver: &Diver, rng: &mut impl Rng) -> Style {
        let lean = match diver.stance {
            super::body::Stance::Hover => rng.random_range(-0.05..0.2),
            super::body::Stance::Kneel => rng.random_range(-0.05..0.1),
        };
        // Now and then a sign is given half-heartedly: small and low.
        let lazy = rng.random_bool(0.08);
        Style {
            speed: diver.speed * rng.random_range(0.85..1.15),
            amp: diver.amplitude * rng.random_range(0.85..1.15) * if lazy { 0.55 } else { 1.0 },
            height: diver.droop + 0.07 * normal(rng) + if lazy { 0.08 } else { 0.0 },
            reach: rng.random_range(0.8..1.15),
            tilt: std::array::from_fn(|_| 0.2 * normal(rng)),
            shape_noise: std::array::from_fn(|i| diver.shape_bias[i] + 0.09 * normal(rng)),
            period: rng.random_range(0.85..1.15),
            side: 0.05 * normal(rng),
            variant: rng.random_bool(0.4),
            wander: std::array::from_fn(|i| {
                if i < 3 {
                    rng.random_range(0.0..TAU)
                } else {
                    rng.random_range(0.3..0.8)
                }
            }),
            lean,
            fidget: rng
                .random_bool(0.3)
                .then(|| (rng.random_range(0.0..1.4), rng.random_range(0.6..1.3))),
            perf: None,
        }
    }

    /// Perform with `perf`: its form, and its tempo, size and reach on top of the diver's.
    pub fn with_performance(mut self, perf: Option<Performance>) -> Style {
        if let Some(p) = perf {
            self.speed *= p.speed;
            self.amp *= p.amp;
            self.reach *= p.reach;
        }
        self.perf = perf;
        self
    }

    /// The form `g` is performed in.
    pub fn form(&self, g: Gesture) -> Form {
        if let Some(p) = self.perf {
            return p.form;
        }
        let alt = self.variant;
        match g {
            Gesture::Okay => Form::OkayRing,
            Gesture::Ascend => Form::AscendStill,
            Gesture::Descend => Form::DescendStill,
            Gesture::Stop => Form::StopPalm,
            Gesture::Level => Form::LevelDrift,
            Gesture::BuddyUp if alt => Form::BuddyVertical,
            Gesture::BuddyUp => Form::BuddyPump,
            Gesture::Left | Gesture::Right if alt => Form::TurnPointSweep,
            Gesture::Left | Gesture::Right => Form::TurnFlatSweep,
            Gesture::You => Form::YouPush,
            Gesture::Me | Gesture::None => Form::MePoint,
            Gesture::FollowMe => Form::FollowPointBack,
        }
    }

    /// Slow wander of a held hand (m), different per axis.
    pub(crate) fn wander_at(&self, t: f64, size: f64) -> V3 {
        let w = &self.wander;
        V3::new(
            (w[3] * TAU * t + w[0]).sin(),
            (w[4] * TAU * t + w[1]).sin() * 0.8,
            (w[5] * TAU * t + w[2]).sin() * 0.6,
        ) * size
    }

    fn tilt_rot(&self) -> Rotation3<f64> {
        Rotation3::from_euler_angles(self.tilt[0], self.tilt[1], self.tilt[2])
    }
}

/// `0..1` with zero slope at both ends.
pub fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// Repeated out-and-back movement, 0 -> 1 -> 0, starting at 0.
pub(crate) fn out_and_back(t: f64, period: f64) -> f64 {
    0.5 - 0.5 * (TAU * t / period).cos()
}

pub(crate) fn unit(x: f64, y: f64, z: f64) -> V3 {
    Vector3::new(x, y, z).normalize()
}

const DEFAULT_POLE: [f64; 3] = [0.35, 1.0, 0.4];

pub(crate) fn target(wrist: V3, f: V3, n: V3, shape: HandShape) -> ArmTarget {
    let n = (n - f * n.dot(&f)).normalize();
    ArmTarget {
        wrist,
        f,
        n,
        shape,
        pole: V3::from(DEFAULT_POLE),
    }
}

/// Canonical shoulder position.
fn shoulder(d: &Diver, breath: f64) -> V3 {
    d.shoulder(breath)
}

/// The arms at rest, for the diver's idle style, at absolute time `t`.
/// `tau` is the time into the current span (for the off hand's fidget).
pub fn idle_arms(d: &Diver, st: &Style, t: f64, tau: f64, breath: f64) -> [ArmTarget; 2] {
    let sh = shoulder(d, breath);
    let hang = |k: f64| {
        let wrist = V3::new(d.shoulder_half * 0.95, sh.y + 0.5 * (d.reach() / 0.57), -0.1)
            + st.wander_at(t * 0.7 + k, 0.015);
        target(
            wrist,
            unit(0.05, 1.0, -0.15),
            unit(-1.0, 0.0, 0.0),
            HandShape::RELAXED,
        )
    };
    let clasp = |k: f64| {
        let wrist = V3::new(0.07, sh.y + 0.40, -0.22) + st.wander_at(t * 0.6 + k, 0.01);
        target(
            wrist,
            unit(-1.0, 0.35, -0.2),
            unit(0.0, -1.0, 0.2),
            HandShape::RELAXED,
        )
    };
    let inflator = || {
        let wrist = V3::new(0.1, sh.y + 0.2, -0.2) + st.wander_at(t * 0.5, 0.01);
        let shape = HandShape::RELAXED.perturbed([0.3, 0.3, 0.3, 0.3, 0.2]);
        target(wrist, unit(-0.3, -1.0, 0.0), unit(0.0, 0.0, 1.0), shape)
    };
    let mut arms = match d.idle {
        IdleStyle::Hanging => [hang(0.0), hang(1.7)],
        IdleStyle::Clasped => [clasp(0.0), clasp(1.3)],
        IdleStyle::Inflator => [inflator(), hang(1.7)],
    };
    if let Some((start, dur)) = st.fidget {
        let x = (tau - start) / dur;
        if (0.0..1.0).contains(&x) {
            let w = (PI * x).sin().powi(2);
            let mask = target(
                V3::new(0.05, sh.y - diver_face_height(d), -0.16),
                unit(-0.2, -1.0, 0.1),
                unit(0.0, 0.0, 1.0),
                HandShape::RELAXED,
            );
            let off = d.dominant.other().slot();
            arms[off] = arms[off].lerp(&mask, w);
        }
    }
    arms
}

/// Height of the mask above the shoulder line (m).
fn diver_face_height(d: &Diver) -> f64 {
    d.neck + 0.1 * d.head
}

/// Arms tucked along the body while swimming.
pub fn swim_arms(d: &Diver, t: f64) -> [ArmTarget; 2] {
    let arm = |k: f64| {
        let wrist = V3::new(d.hip_half + 0.06, 0.02 + 0.02 * (1.1 * TAU * t + k).sin(), -0.05);
        target(
            wrist,
            unit(-0.2, 1.0, 0.3),
            unit(-1.0, 0.0, 0.0),
            HandShape::RELAXED,
        )
    };
    [arm(0.0), arm(PI)]
}

/// Which arm signs `g`: the dominant one; for LEFT/RIGHT the arm on the side indicated (or the dominant
/// one, across the body, for divers with that habit); both for BUDDY_UP (`None`).
pub fn acting_side(g: Gesture, d: &Diver) -> Option<Side> {
    match g {
        Gesture::Left | Gesture::Right if d.cross_body => Some(d.dominant),
        Gesture::Left => Some(Side::Left),
        Gesture::Right => Some(Side::Right),
        Gesture::BuddyUp => None,
        _ => Some(d.dominant),
    }
}

/// Which arm signs `g` in this performance: [`acting_side`], or the other arm when the performance
/// uses the other hand.
pub fn signing_side(g: Gesture, d: &Diver, st: &Style) -> Option<Side> {
    let side = acting_side(g, d);
    match st.perf {
        Some(p) if p.other_hand => side.map(Side::other),
        _ => side,
    }
}

/// The side a LEFT/RIGHT sign points to.
fn pointed_side(g: Gesture) -> Side {
    if g == Gesture::Left {
        Side::Left
    } else {
        Side::Right
    }
}

/// Target of the signalling arm `tau` seconds after the onset of `g`.
fn signal(g: Gesture, d: &Diver, st: &Style, tau: f64, breath: f64) -> ArmTarget {
    let sh = shoulder(d, breath) + V3::new(st.side, 0.0, 0.0);
    let mut m = tau * st.speed / st.period; // motion time
    if let Some(p) = st.perf {
        m = p.motion_time(m);
    }
    let a = st.amp;
    let h = st.height;
    let r = st.reach;
    let held = st.wander_at(tau, 0.012 * a);
    let form = st.form(g);
    let across = signing_side(g, d, st) != Some(pointed_side(g));
    let mut t = match form {
        _ if g == Gesture::None => return idle_arms(d, st, tau, tau, breath)[d.dominant.slot()],
        Form::AscendStill => target(
            sh + V3::new(0.08, 0.12 + h, -0.36 * r) + held,
            unit(0.15, 0.0, -1.0),
            unit(-1.0, 0.0, 0.0),
            HandShape::THUMB_OUT,
        ),
        Form::DescendStill => target(
            sh + V3::new(0.08, 0.16 + h, -0.36 * r) + held,
            unit(0.15, 0.05, -1.0),
            unit(1.0, 0.0, 0.0),
            HandShape::THUMB_OUT,
        ),
        Form::OkayRing => target(
            sh + V3::new(0.1, 0.04 + h, -0.3 * r) + held,
            unit(0.05, -1.0, -0.25),
            unit(0.0, -0.25, -1.0),
            HandShape::RING,
        ),
        Form::StopPalm => target(
            sh + V3::new(0.05, 0.02 + h, -0.42 * r) + held,
            unit(0.0, -1.0, -0.1),
            unit(0.0, 0.0, -1.0),
            HandShape::FLAT,
        ),
        Form::LevelDrift => {
            // Held flat, palm down; a slow, small side-to-side drift of the flat hand.
            let sway = V3::new(0.02 * a * (0.5 * TAU * tau + st.wander[0]).sin(), 0.0, 0.0);
            target(
                sh + V3::new(0.02, 0.18 + h, -0.38 * r) + held + sway,
                unit(-0.25, 0.05, -1.0),
                unit(0.0, 1.0, 0.0),
                HandShape::FLAT,
            )
        }
        Form::MePoint => {
            let chest = V3::new(0.03, sh.y + 0.16, -0.14);
            let wrist = chest + V3::new(0.1, 0.07 + 0.5 * h, -0.14) * d.hand + held * 0.5;
            target(
                wrist,
                (chest - wrist).normalize(),
                unit(0.0, 1.0, 0.0),
                HandShape::POINT,
            )
        }
        Form::YouPush => {
            let e = out_and_back(m, 0.8) * a;
            let wrist = sh + V3::new(0.02, 0.12 + h * 0.5, -0.28 - 0.24 * e) + held * 0.5;
            target(
                wrist,
                unit(0.0, 0.05, -1.0),
                unit(0.0, 1.0, 0.0),
                HandShape::POINT,
            )
        }
        Form::FollowPointBack => {
            // Point at the buddy, then swing the pointing hand back over the shoulder, repeatedly.
            let period = 1.1;
            let w = out_and_back(m, period);
            let out = target(
                sh + V3::new(0.05, 0.08 + h * 0.5, -0.5 * r),
                unit(0.0, 0.05, -1.0),
                unit(0.0, 1.0, 0.0),
                HandShape::POINT,
            );
            let back = target(
                sh + V3::new(0.1, -0.12, -0.14 + 0.06 * (1.0 - a)),
                unit(0.0, -0.6, 0.8),
                unit(-1.0, 0.0, 0.0),
                HandShape::POINT,
            );
            out.lerp(&back, w)
        }
        Form::TurnFlatSweep | Form::TurnPointSweep => {
            // Sweep the hand from in front of the chest (flat, palm down, fingers forward) out to the side
            // being indicated, turning the fingers to point that way.
            let e = out_and_back(m, 1.0);
            let shape = if form == Form::TurnPointSweep {
                HandShape::POINT
            } else {
                HandShape::FLAT
            };
            let from = target(
                V3::new(0.04, sh.y + 0.17 + h * 0.5, -0.32 * r),
                unit(0.1, 0.05, -1.0),
                unit(0.0, 1.0, 0.0),
                shape,
            );
            let to = if across {
                // The dominant hand points across the body to the other side.
                target(
                    V3::new(-0.32 * a.min(1.15), sh.y + 0.1 + h * 0.3, -0.32),
                    unit(-1.0, 0.0, -0.3),
                    unit(0.0, 0.6, -0.8),
                    shape,
                )
            } else {
                target(
                    sh + V3::new(0.45 * a.min(1.15), 0.04 + h * 0.3, -0.18),
                    unit(1.0, 0.0, -0.2),
                    unit(0.0, 0.6, -0.8),
                    shape,
                )
            };
            let mut tg = from.lerp(&to, e);
            tg.pole = V3::new(0.1, 0.6, 1.0);
            tg
        }
        Form::BuddyPump | Form::BuddyVertical => {
            // Both index fingers side by side, the pair moved together back and forth.
            let osc = (TAU * m / 0.6).sin() * a;
            let along = if form == Form::BuddyVertical {
                V3::new(0.0, 0.05 * osc, 0.0)
            } else {
                V3::new(0.0, 0.02 * osc, -0.06 * osc)
            };
            let wrist = V3::new(0.05, sh.y + 0.22 + h * 0.5, -0.33 * r) + along;
            target(
                wrist,
                unit(-0.12, -0.35, -1.0),
                unit(-1.0, 0.0, 0.0),
                HandShape::POINT,
            )
        }
        other => forms::target_of(
            other,
            &forms::Pose {
                d,
                sh,
                m,
                a,
                h,
                r,
                held,
                across,
            },
        ),
    };
    let habit = d.habits.get(g.index()).copied().unwrap_or_default();
    t.wrist += V3::new(habit[0], habit[1], habit[2]) * if g == Gesture::Me { 0.3 } else { 1.0 };
    let rot = st.tilt_rot() * Rotation3::from_euler_angles(habit[3], habit[4], habit[5]);
    t.f = rot * t.f;
    t.n = rot * t.n;
    t.shape = t.shape.perturbed(st.shape_noise);
    t
}

/// Both arms `tau` seconds after the onset of `g`; the arm that does not sign stays idle (`idle`).
pub fn gesture_arms(
    g: Gesture,
    d: &Diver,
    st: &Style,
    tau: f64,
    breath: f64,
    idle: [ArmTarget; 2],
) -> [ArmTarget; 2] {
    match signing_side(g, d, st) {
        Some(side) => {
            let mut arms = idle;
            arms[side.slot()] = signal(g, d, st, tau, breath);
            arms
        }
        None => {
            let a = signal(g, d, st, tau, breath);
            // The off hand mirrors the signalling one without the per-clip tilt asymmetry mattering.
            [a, a]
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn dynamic_signs_move_and_static_ones_hold() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let d = Diver::sample(0, &mut rng);
        let st = Style::sample(&d, &mut rng);
        let travel = |g: Gesture| {
            let side = acting_side(g, &d).unwrap_or(Side::Right).slot();
            let idle = idle_arms(&d, &st, 0.0, 0.0, 0.0);
            let pts: Vec<V3> = (0..40)
                .map(|k| gesture_arms(g, &d, &st, 0.3 + k as f64 / 30.0, 0.0, idle)[side].wrist)
                .collect();
            pts.windows(2).map(|w| (w[1] - w[0]).norm()).sum::<f64>()
        };
        for g in [
            Gesture::You,
            Gesture::FollowMe,
            Gesture::Left,
            Gesture::Right,
            Gesture::BuddyUp,
        ] {
            assert!(travel(g) > 0.1, "{g:?} travels {}", travel(g));
        }
        for g in [
            Gesture::Ascend,
            Gesture::Descend,
            Gesture::Okay,
            Gesture::Stop,
            Gesture::Me,
        ] {
            assert!(travel(g) < 0.1, "{g:?} travels {}", travel(g));
        }
    }
}
