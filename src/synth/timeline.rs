//! A diver's performance over time: a sequence of actions (idle, swimming, signs) with smooth
//! transitions, evaluated to a body state at any instant.

use std::f64::consts::{FRAC_PI_2, TAU};

use nalgebra::{UnitQuaternion, Vector3};

use super::activity::{self, Activity};
use super::body::{BodyState, Diver};
use super::gestures::{self, Style, smoothstep};
use super::hand::V3;
use crate::gesture::Gesture;

/// What the diver does during one span.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Action {
    Idle,
    /// Swim across to a new spot, `to` being the hip-centre offset (m) reached at the end.
    Swim {
        to: V3,
        heading: f64,
    },
    Sign(Gesture),
    /// Hand activity that is not a command (labelled `NONE`).
    Activity(Activity),
}

/// One action from `start` (s) until the next span begins.
#[derive(Debug, Clone, PartialEq)]
pub struct Span {
    pub action: Action,
    pub start: f64,
    pub style: Style,
}

/// The whole performance.
#[derive(Debug, Clone, PartialEq)]
pub struct Timeline {
    pub spans: Vec<Span>,
    /// Phases of breathing and hover drift.
    pub phase: [f64; 4],
}

/// Hover drift amplitude (m) and breathing period (s).
const DRIFT: f64 = 0.03;
const BREATH_PERIOD: f64 = 4.2;

struct Eval {
    arms: [super::body::ArmTarget; 2],
    rot: UnitQuaternion<f64>,
    pos: V3,
    kick: f64,
}

impl Timeline {
    /// Index of the span active at `t`.
    fn span_at(&self, t: f64) -> usize {
        self.spans.iter().rposition(|s| s.start <= t).unwrap_or(0)
    }

    /// Where the diver hovers during span `k` (the end of the last swim before it).
    fn home(&self, k: usize) -> V3 {
        self.spans[..=k]
            .iter()
            .rev()
            .find_map(|s| match s.action {
                Action::Swim { to, .. } => Some(to),
                _ => None,
            })
            .unwrap_or_else(V3::zeros)
    }

    fn eval(&self, d: &Diver, k: usize, t: f64, breath: f64) -> Eval {
        let span = &self.spans[k];
        let tau = t - span.start;
        let st = &span.style;
        let p = &self.phase;
        let drift = V3::new(
            (TAU * 0.11 * t + p[1]).sin(),
            (TAU * 0.07 * t + p[2]).sin() * 0.6,
            (TAU * 0.05 * t + p[3]).sin(),
        ) * DRIFT;
        let sway = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 0.04 * (TAU * 0.09 * t + p[2]).sin())
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), st.lean + 0.02 * breath);
        let idle = gestures::idle_arms(d, st, t, tau, breath);
        match span.action {
            Action::Idle => Eval {
                arms: idle,
                rot: sway,
                pos: self.home(k) + drift,
                kick: 0.0,
            },
            Action::Sign(g) => Eval {
                arms: gestures::gesture_arms(g, d, st, tau, breath, idle),
                rot: sway,
                pos: self.home(k) + drift,
                kick: 0.0,
            },
            Action::Activity(a) => Eval {
                arms: activity::activity_arms(a, d, st, tau, breath, idle),
                rot: sway,
                pos: self.home(k) + drift,
                kick: 0.0,
            },
            Action::Swim { to, heading } => {
                let from = if k == 0 { V3::zeros() } else { self.home(k - 1) };
                let dur = self
                    .spans
                    .get(k + 1)
                    .map_or(4.0, |n| n.start - span.start)
                    .max(0.5);
                let w = smoothstep(tau / dur);
                // Prone and turned side-on while crossing; the turn eases in and out with the travel.
                let turn = (std::f64::consts::PI * w).sin().max(0.0).powf(0.3);
                let rot = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), heading * FRAC_PI_2 * turn)
                    * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 1.25 * turn)
                    * sway;
                Eval {
                    arms: gestures::swim_arms(d, t),
                    rot,
                    pos: from + (to - from) * w + drift,
                    kick: 0.35 * (TAU * 1.2 * t).sin() * turn,
                }
            }
        }
    }

    /// The diver's body at time `t`.
    pub fn state_at(&self, d: &Diver, t: f64) -> BodyState {
        let breath = (TAU * t / BREATH_PERIOD + self.phase[0]).sin();
        let k = self.span_at(t);
        let mut e = self.eval(d, k, t, breath);
        if k > 0 {
            let span = &self.spans[k];
            let trans = match span.action {
                Action::Swim { .. } => 0.8,
                _ => 0.38 / span.style.speed,
            };
            let tau = t - span.start;
            if tau < trans {
                let prev = self.eval(d, k - 1, t, breath);
                let w = smoothstep(tau / trans);
                let arms = [prev.arms[0].lerp(&e.arms[0], w), prev.arms[1].lerp(&e.arms[1], w)];
                e = Eval {
                    arms,
                    rot: prev.rot.slerp(&e.rot, w),
                    pos: prev.pos + (e.pos - prev.pos) * w,
                    kick: prev.kick + (e.kick - prev.kick) * w,
                };
            }
        }
        let head_yaw = 0.08 * (TAU * 0.13 * t + self.phase[3]).sin();
        BodyState {
            arms: e.arms,
            root_rot: e.rot,
            root_pos: e.pos,
            breath,
            kick: e.kick,
            head_yaw,
        }
    }
}
