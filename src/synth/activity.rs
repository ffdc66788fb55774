//! What divers do with their hands between signals that is not a command: handling gear, pointing and
//! waving, and the diving signs that look like ours but are not in the vocabulary ("not OK" rocks a
//! flat hand like LEVEL, "low on air" holds a fist to the chest like ME). Recordings label all of it
//! `NONE`, so a command fired there counts as false. Sources: docs/synthetic-divers.md.
//!
//! Targets are written in the canonical arm frame of the arm that acts (x outwards on its side, y down,
//! z towards the diver's back), like the signs in `gestures`.

use std::f64::consts::TAU;

use nalgebra::{Rotation3, Unit};
use rand::Rng;
use serde::Serialize;

use super::body::{ArmTarget, Diver, Side};
use super::gestures::{Style, out_and_back, target, unit};
use super::hand::{HandShape, V3};

/// A group of non-command activities.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ActivityFamily {
    /// Mask, ears, inflator, dump valve, gauge, computer, straps.
    Gear,
    /// Pointing at things, waving to a buddy.
    Social,
    /// Diving signs outside the vocabulary that look like its commands.
    LookAlike,
}

impl ActivityFamily {
    pub const ALL: [ActivityFamily; 3] = [
        ActivityFamily::Gear,
        ActivityFamily::Social,
        ActivityFamily::LookAlike,
    ];
    pub fn name(self) -> &'static str {
        match self {
            ActivityFamily::Gear => "gear",
            ActivityFamily::Social => "social",
            ActivityFamily::LookAlike => "lookalike",
        }
    }
    pub fn activities(self) -> &'static [Activity] {
        use Activity::*;
        match self {
            ActivityFamily::Gear => &[MaskClear, Equalise, Inflator, DumpValve, Gauge, Computer, Strap],
            ActivityFamily::Social => &[PointAt, Wave],
            ActivityFamily::LookAlike => &[NotOk, LowOnAir, OutOfAir, ShareAir],
        }
    }
}

/// One non-command activity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(into = "&'static str")]
pub enum Activity {
    /// Hand up to the top of the mask frame, pressing it to the face (clearing or re-seating it).
    MaskClear,
    /// Thumb and index pinching the nose.
    Equalise,
    /// Left hand raising the inflator hose, thumb on its buttons.
    Inflator,
    /// Left hand pulling the dump valve cord at the left shoulder.
    DumpValve,
    /// Left hand holding the gauge console in front of the chest.
    Gauge,
    /// Left wrist raised in front of the face, forearm across, to read the computer.
    Computer,
    /// Hand tugging a shoulder strap.
    Strap,
    /// Arm extended, index pointing at something below or to the side (marine life).
    PointAt,
    /// Open hand raised and waved to a buddy.
    Wave,
    /// "Not OK / problem": flat hand, palm down, rocked about the forearm, then pointing at the ear.
    NotOk,
    /// "Low on air": fist held against the chest.
    LowOnAir,
    /// "Out of air": flat hand cutting across the throat.
    OutOfAir,
    /// "Share air": flat hand moved between the mouth and the buddy.
    ShareAir,
}

impl From<Activity> for &'static str {
    fn from(a: Activity) -> &'static str {
        a.name()
    }
}

impl Activity {
    pub fn name(self) -> &'static str {
        match self {
            Activity::MaskClear => "mask-clear",
            Activity::Equalise => "equalise",
            Activity::Inflator => "inflator",
            Activity::DumpValve => "dump-valve",
            Activity::Gauge => "gauge",
            Activity::Computer => "computer",
            Activity::Strap => "strap",
            Activity::PointAt => "point-at",
            Activity::Wave => "wave",
            Activity::NotOk => "not-ok",
            Activity::LowOnAir => "low-on-air",
            Activity::OutOfAir => "out-of-air",
            Activity::ShareAir => "share-air",
        }
    }

    pub fn family(self) -> ActivityFamily {
        ActivityFamily::ALL
            .into_iter()
            .find(|f| f.activities().contains(&self))
            .unwrap_or(ActivityFamily::Gear)
    }

    /// Every activity of the listed families, in family order.
    pub fn pool(families: &[ActivityFamily]) -> Vec<Activity> {
        families
            .iter()
            .flat_map(|f| f.activities().iter().copied())
            .collect()
    }

    /// How long the activity lasts (s).
    pub fn duration(self, rng: &mut impl Rng) -> f64 {
        let (lo, hi) = match self {
            Activity::MaskClear | Activity::Equalise | Activity::Wave | Activity::ShareAir => (1.5, 3.0),
            Activity::Inflator | Activity::Gauge | Activity::Computer => (2.0, 4.0),
            Activity::DumpValve | Activity::Strap | Activity::PointAt => (1.2, 2.5),
            Activity::NotOk => (2.0, 3.5),
            Activity::LowOnAir | Activity::OutOfAir => (1.2, 2.5),
        };
        rng.random_range(lo..hi)
    }

    /// The arm that acts: gear on its usual side, everything else with the dominant hand.
    pub fn side(self, d: &Diver) -> Side {
        match self {
            Activity::Inflator | Activity::Gauge | Activity::Computer | Activity::DumpValve => Side::Left,
            _ => d.dominant,
        }
    }
}

/// Both arms `tau` seconds into `act`; the arm that does not act keeps its idle target.
pub fn activity_arms(
    act: Activity,
    d: &Diver,
    st: &Style,
    tau: f64,
    breath: f64,
    idle: [ArmTarget; 2],
) -> [ArmTarget; 2] {
    let mut arms = idle;
    let side = act.side(d);
    arms[side.slot()] = arm(act, d, st, tau, breath);
    arms
}

fn arm(act: Activity, d: &Diver, st: &Style, tau: f64, breath: f64) -> ArmTarget {
    let sh = d.shoulder(breath);
    let m = tau * st.speed;
    let a = st.amp;
    // Wrist heights of the face (mask, nose) and throat, from the head model in `body`.
    let face = sh.y - d.neck - 0.06 * d.head;
    let throat = sh.y - 0.5 * d.neck;
    let chest = V3::new(0.03, sh.y + 0.16, -0.14);
    let wobble = V3::new((1.3 * TAU * tau).sin(), (0.9 * TAU * tau + 1.0).sin(), 0.0) * 0.006;
    match act {
        Activity::MaskClear => {
            let press = 0.015 * out_and_back(m, 0.7);
            target(
                V3::new(0.04, face + 0.12, -0.2 - press) + wobble,
                unit(-0.15, -1.0, 0.15),
                unit(0.0, 0.0, 1.0),
                HandShape::FLAT.lerp(&HandShape::RELAXED, 0.4),
            )
        }
        Activity::Equalise => target(
            V3::new(0.03, face + 0.05, -0.24) + wobble,
            unit(-0.35, -1.0, 0.45),
            unit(0.0, 0.3, 1.0),
            HandShape::PINCH,
        ),
        Activity::Inflator => {
            let press = out_and_back(m, 0.5);
            let shape = HandShape {
                thumb_flex: 0.5 + 0.3 * press,
                ..HandShape::FIST
            };
            target(
                V3::new(0.14, sh.y + 0.02 + 0.2 * (1.0 - a.min(1.0)), -0.2) + wobble,
                unit(-0.3, -1.0, -0.2),
                unit(-1.0, 0.2, 0.0),
                shape,
            )
        }
        Activity::DumpValve => {
            let pull = out_and_back(m, 0.8);
            target(
                V3::new(0.12, sh.y - 0.04 + 0.1 * pull, -0.1),
                unit(0.0, -1.0, -0.2),
                unit(0.0, 0.0, 1.0),
                HandShape::FIST,
            )
        }
        Activity::Gauge => target(
            V3::new(0.02, sh.y + 0.22, -0.3) + wobble,
            unit(-0.6, -0.3, -0.8),
            unit(0.0, -0.8, 0.6),
            HandShape::RELAXED.perturbed([0.2, 0.2, 0.2, 0.2, 0.1]),
        ),
        Activity::Computer => target(
            V3::new(-0.04, sh.y + 0.04, -0.33) + wobble,
            unit(-1.0, 0.0, 0.1),
            unit(0.0, 1.0, 0.0),
            HandShape::RELAXED,
        ),
        Activity::Strap => {
            let tug = out_and_back(m, 0.6);
            target(
                V3::new(0.1, sh.y + 0.1 + 0.06 * tug, -0.13),
                unit(0.0, -1.0, -0.2),
                unit(0.0, 0.0, 1.0),
                HandShape::FIST,
            )
        }
        Activity::PointAt => {
            // Somewhere below or beside the diver, fixed for the span.
            let dir = unit(
                0.2 + 0.5 * st.wander[0].sin(),
                0.5 + 0.3 * st.wander[1].cos(),
                -0.8,
            );
            target(
                sh + dir * (0.48 * st.reach.min(1.1)) + st_wander(st, tau),
                dir,
                unit(0.0, 1.0, 0.0),
                HandShape::POINT,
            )
        }
        Activity::Wave => {
            let s = (TAU * 1.8 * m).sin();
            target(
                sh + V3::new(0.1 + 0.06 * a * s, -0.06 + st.height, -0.22),
                unit(0.25 * s, -1.0, -0.1),
                unit(0.0, 0.0, -1.0),
                HandShape {
                    spread: 0.5,
                    ..HandShape::FLAT
                },
            )
        }
        Activity::NotOk => {
            let f = unit(-0.25, 0.05, -1.0);
            let rock = 0.45 * (TAU * 1.4 * m).sin();
            let n = Rotation3::from_axis_angle(&Unit::new_normalize(f), rock) * unit(0.0, 1.0, 0.0);
            let flat = target(
                sh + V3::new(0.02, 0.18 + st.height, -0.36) + st_wander(st, tau),
                f,
                n,
                HandShape::FLAT,
            );
            // Then the problem is shown: a finger at the ear.
            let ear = target(
                V3::new(0.14, face + 0.12, -0.06),
                unit(-0.3, -1.0, 0.3),
                unit(-1.0, 0.0, 0.0),
                HandShape::POINT,
            );
            flat.lerp(&ear, super::gestures::smoothstep((tau - 1.4) / 0.4))
        }
        Activity::LowOnAir => {
            let wrist = chest + V3::new(0.09, 0.08, -0.07) + wobble;
            target(
                wrist,
                (chest - wrist).normalize(),
                unit(0.0, 1.0, 0.0),
                HandShape::FIST,
            )
        }
        Activity::OutOfAir => {
            let cut = out_and_back(m, 0.7);
            target(
                V3::new(0.13 - 0.14 * cut, throat + 0.03, -0.13),
                unit(-1.0, -0.15, 0.0),
                unit(0.0, 1.0, 0.0),
                HandShape::FLAT,
            )
        }
        Activity::ShareAir => {
            let e = out_and_back(m, 1.2);
            let mouth = target(
                V3::new(0.03, face + 0.09, -0.22),
                unit(0.0, -0.4, -1.0),
                unit(0.0, 1.0, 0.0),
                HandShape::FLAT,
            );
            let buddy = target(
                sh + V3::new(0.0, 0.06, -0.48),
                unit(0.0, -0.1, -1.0),
                unit(0.0, 1.0, 0.0),
                HandShape::FLAT,
            );
            mouth.lerp(&buddy, e)
        }
    }
}

fn st_wander(st: &Style, tau: f64) -> V3 {
    st.wander_at(tau, 0.012)
}
