//! The forms of the signs beyond the classic ones (docs/synthetic-divers.md lists each with its source):
//! arm targets in the canonical arm frame, like the classic forms in the parent module.

use std::f64::consts::TAU;

use super::{out_and_back, smoothstep, target, unit};
use crate::synth::body::{ArmTarget, Diver};
use crate::synth::hand::{HandShape, V3};
use crate::synth::variants::Form;

/// What every form is placed from: the diver, the shoulder (with the clip's sideways offset), motion
/// time, movement size, how low and how far out the hand is held, the slow wander
/// of a held hand, and whether a LEFT / RIGHT sign points across the body.
pub(super) struct Pose<'a> {
    pub d: &'a Diver,
    pub sh: V3,
    pub m: f64,
    pub a: f64,
    pub h: f64,
    pub r: f64,
    pub held: V3,
    pub across: bool,
}

/// The index finger pointing to the side a LEFT / RIGHT sign indicates, arm well out.
fn side_point(p: &Pose, out: f64) -> ArmTarget {
    let (sh, a, h) = (p.sh, p.a.min(1.15), p.h);
    if p.across {
        target(
            V3::new(-0.28 * a * out, sh.y + 0.12 + h * 0.3, -0.3),
            unit(-1.0, 0.0, -0.3),
            unit(0.0, 1.0, 0.0),
            HandShape::POINT,
        )
    } else {
        target(
            sh + V3::new(0.38 * a * out, 0.06 + h * 0.3, -0.22),
            unit(1.0, 0.05, -0.35),
            unit(0.0, 1.0, 0.0),
            HandShape::POINT,
        )
    }
}

/// The classic ME target: the index pointing back at the diver's chest.
fn point_at_chest(p: &Pose, shape: HandShape, back: f64) -> ArmTarget {
    let chest = V3::new(0.03, p.sh.y + 0.16, -0.14);
    let wrist = chest + V3::new(0.1, 0.07 + 0.5 * p.h, -0.14 - back) * p.d.hand + p.held * 0.5;
    target(wrist, (chest - wrist).normalize(), unit(0.0, 1.0, 0.0), shape)
}

/// Pointing at the buddy (the camera), arm forward.
fn point_forward(p: &Pose, depth: f64) -> ArmTarget {
    target(
        p.sh + V3::new(0.05, 0.08 + p.h * 0.5, -depth * p.r),
        unit(0.0, 0.05, -1.0),
        unit(0.0, 1.0, 0.0),
        HandShape::POINT,
    )
}

pub(super) fn target_of(form: Form, p: &Pose) -> ArmTarget {
    let (sh, m, a, h, r, held) = (p.sh, p.m, p.a, p.h, p.r, p.held);
    match form {
        Form::OkayClosed => target(
            sh + V3::new(0.1, 0.04 + h, -0.3 * r) + held,
            unit(0.05, -1.0, -0.25),
            unit(0.0, -0.25, -1.0),
            HandShape::CLOSED_O,
        ),
        Form::OkayPushed => {
            let push = 0.07 * a * out_and_back(m, 1.2);
            target(
                sh + V3::new(0.1, 0.04 + h, -0.3 * r - push) + held,
                unit(0.05, -1.0, -0.25),
                unit(0.0, -0.25, -1.0),
                HandShape::RING,
            )
        }
        Form::OkayHead => {
            // The hand laid on top of the head, elbow out: the arm and head make the "O".
            let top = sh.y - p.d.neck - 0.25 * p.d.head;
            let mut t = target(
                V3::new(0.08, top, -0.01) + held * 0.5,
                unit(-1.0, 0.25, 0.0),
                unit(0.0, 1.0, 0.1),
                HandShape::FLAT.lerp(&HandShape::RELAXED, 0.5),
            );
            t.pole = V3::new(1.0, -0.4, 0.3);
            t
        }
        Form::AscendRising => target(
            sh + V3::new(0.08, 0.12 + h - 0.1 * a * out_and_back(m, 0.9), -0.36 * r) + held,
            unit(0.15, 0.0, -1.0),
            unit(-1.0, 0.0, 0.0),
            HandShape::THUMB_OUT,
        ),
        Form::DescendSinking => target(
            sh + V3::new(0.08, 0.16 + h + 0.1 * a * out_and_back(m, 0.9), -0.36 * r) + held,
            unit(0.15, 0.05, -1.0),
            unit(1.0, 0.0, 0.0),
            HandShape::THUMB_OUT,
        ),
        Form::StopFist => target(
            sh + V3::new(0.06, -0.02 + h, -0.34 * r) + held,
            unit(0.0, -1.0, -0.15),
            unit(0.0, 0.0, -1.0),
            HandShape::FIST,
        ),
        Form::LevelSweep => {
            // The textbook LEVEL: the flat hand moved slowly and widely side to side.
            let sway = V3::new(0.1 * a * (TAU * m / 2.2).sin(), 0.0, 0.0);
            target(
                sh + V3::new(0.0, 0.18 + h, -0.38 * r) + held + sway,
                unit(-0.25, 0.05, -1.0),
                unit(0.0, 1.0, 0.0),
                HandShape::FLAT,
            )
        }
        Form::BuddyTap | Form::BuddyPressed => {
            // Both index fingers side by side; tapped together (the hands part and meet) or pressed.
            let part = if form == Form::BuddyTap {
                0.04 * a * out_and_back(m, 0.45)
            } else {
                0.0
            };
            target(
                V3::new(0.045 + part, sh.y + 0.22 + h * 0.5, -0.33 * r) + held * 0.5,
                unit(-0.12, -0.35, -1.0),
                unit(-1.0, 0.0, 0.0),
                HandShape::POINT,
            )
        }
        Form::TurnIndex => {
            let mut t = side_point(p, 0.9 + 0.1 * out_and_back(m, 0.7));
            t.wrist += held;
            t.pole = V3::new(0.1, 0.6, 1.0);
            t
        }
        Form::TurnThumb => {
            // Fist with the thumb out to the side indicated: palm up turns the thumb outwards, palm
            // down (across the body) inwards; jabbed that way.
            let e = out_and_back(m, 0.9) * a;
            if p.across {
                target(
                    V3::new(-0.02 - 0.1 * e, sh.y + 0.15 + h * 0.5, -0.3 * r) + held,
                    unit(-0.25, -0.1, -1.0),
                    unit(0.0, 1.0, 0.0),
                    HandShape::THUMB_OUT,
                )
            } else {
                target(
                    sh + V3::new(0.1 + 0.1 * e, 0.12 + h * 0.5, -0.3 * r) + held,
                    unit(0.25, -0.1, -1.0),
                    unit(0.0, -1.0, 0.0),
                    HandShape::THUMB_OUT,
                )
            }
        }
        Form::TurnArmSweep => {
            // The whole arm, hand flat and palm leading, swept from straight ahead out to the side.
            let e = out_and_back(m, 1.3);
            let from = target(
                sh + V3::new(0.02, 0.06 + h * 0.3, -0.5),
                unit(0.0, 0.05, -1.0),
                unit(if p.across { -1.0 } else { 1.0 }, 0.0, 0.0),
                HandShape::FLAT,
            );
            let to = if p.across {
                target(
                    V3::new(-0.3 * a.min(1.15), sh.y + 0.08 + h * 0.3, -0.35),
                    unit(-1.0, 0.0, -0.4),
                    unit(0.0, 0.0, 1.0),
                    HandShape::FLAT,
                )
            } else {
                target(
                    sh + V3::new(0.5 * a.min(1.1), 0.06 + h * 0.3, -0.12),
                    unit(1.0, 0.05, -0.2),
                    unit(0.0, 0.0, 1.0),
                    HandShape::FLAT,
                )
            };
            let mut t = from.lerp(&to, e);
            t.pole = V3::new(0.1, 0.6, 1.0);
            t
        }
        Form::YouExtended => {
            let mut t = point_forward(p, 0.5);
            t.wrist += V3::new(-0.03, 0.02, -0.04 * a * out_and_back(m, 0.6)) + held * 0.5;
            t
        }
        Form::YouClose => {
            let mut t = point_forward(p, 0.2);
            t.wrist += V3::new(-0.07, 0.1, -0.06 * a * out_and_back(m, 0.6)) + held * 0.5;
            t
        }
        Form::MeFingertips => point_at_chest(p, HandShape::FINGERTIPS, 0.0),
        Form::MeTap => point_at_chest(p, HandShape::POINT, 0.05 * a * out_and_back(m, 0.5)),
        Form::MeFlat => {
            // The flat hand laid on the chest, fingers across it.
            let chest = V3::new(0.03, sh.y + 0.16, -0.14);
            target(
                chest + V3::new(0.1, 0.06 + 0.5 * h, -0.03) + held * 0.5,
                unit(-1.0, -0.3, 0.0),
                unit(0.0, 0.0, 1.0),
                HandShape::FLAT,
            )
        }
        Form::FollowSequence => {
            // Point at the buddy, then at oneself, then the way to go; around again.
            let poses = [
                point_forward(p, 0.45),
                point_at_chest(p, HandShape::POINT, 0.0),
                side_point(p, 1.0),
            ];
            let phase = (m / 2.4).fract() * 3.0;
            let k = (phase.floor() as usize).min(2);
            let w = smoothstep((phase - k as f64 - 0.35) / 0.5);
            let mut t = poses[k].lerp(&poses[(k + 1) % 3], w);
            t.pole = V3::new(0.2, 0.8, 0.8);
            t
        }
        Form::FollowBeckon => {
            // Palm up, fingers curling in and the hand drawn towards the body.
            let c = out_and_back(m, 0.8);
            target(
                sh + V3::new(0.04, 0.18 + h * 0.5, -0.4 * r + 0.06 * a * c) + held,
                unit(0.0, -0.2, -1.0),
                unit(0.0, -1.0, -0.2),
                HandShape::FLAT.lerp(&HandShape::CURLED, c),
            )
        }
        Form::FollowSweep => {
            // The arm swung forward from beside the hip to straight ahead, flat hand, palm leading.
            let e = out_and_back(m, 1.4);
            let from = target(
                V3::new(0.2, sh.y + 0.5, 0.08),
                unit(0.0, 1.0, 0.3),
                unit(0.0, 0.0, -1.0),
                HandShape::FLAT,
            );
            let to = target(
                sh + V3::new(0.05, 0.0 + h * 0.3, -0.52 * a.min(1.1)),
                unit(0.0, -0.1, -1.0),
                unit(0.0, -1.0, 0.0),
                HandShape::FLAT,
            );
            from.lerp(&to, 1.0 - e)
        }
        // The classic forms are written in the parent module; `signal` never sends them here.
        Form::OkayRing
        | Form::AscendStill
        | Form::DescendStill
        | Form::StopPalm
        | Form::LevelDrift
        | Form::BuddyPump
        | Form::BuddyVertical
        | Form::TurnFlatSweep
        | Form::TurnPointSweep
        | Form::YouPush
        | Form::MePoint
        | Form::FollowPointBack => point_forward(p, 0.4),
    }
}
