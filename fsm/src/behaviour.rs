//! What a gesture asks the vehicle to do, once it is accepted (and confirmed where the config says so).

use serde::{Deserialize, Serialize};

use crate::command::{Wrench, axis};
use crate::config::MotionConfig;

/// A behaviour a gesture can be mapped to in the `[gestures]` table of the mission config.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Behaviour {
    /// Do nothing (the gesture is recognised but has no effect).
    Ignore,
    /// Heave up at `motion.vertical_speed` for `motion.vertical_s`.
    Ascend,
    /// Heave down at `motion.vertical_speed` for `motion.vertical_s`.
    Descend,
    /// Sway to the vehicle's left at `motion.lateral_speed` for `motion.lateral_s`.
    Left,
    /// Sway to the vehicle's right at `motion.lateral_speed` for `motion.lateral_s`.
    Right,
    /// Surge forward at `motion.surge_speed` for `motion.surge_s` (still never past the stand-off).
    Forward,
    /// Surge backward at `motion.surge_speed` for `motion.surge_s`.
    Back,
    /// Yaw anticlockwise at `motion.turn_rate` for `motion.turn_s`.
    TurnLeft,
    /// Yaw clockwise at `motion.turn_rate` for `motion.turn_s`.
    TurnRight,
    /// Hold depth and heading for `motion.level_s`.
    Level,
    /// Close in on the diver until the box reaches `motion.me_size` (at most the stand-off), or time out.
    Approach,
    /// Follow the diver (the Following state) until another gesture, STOP or loss of the diver.
    Follow,
}

impl Behaviour {
    pub const ALL: [Behaviour; 12] = [
        Behaviour::Ignore,
        Behaviour::Ascend,
        Behaviour::Descend,
        Behaviour::Left,
        Behaviour::Right,
        Behaviour::Forward,
        Behaviour::Back,
        Behaviour::TurnLeft,
        Behaviour::TurnRight,
        Behaviour::Level,
        Behaviour::Approach,
        Behaviour::Follow,
    ];

    /// The config spelling (`turn_left`).
    pub fn name(self) -> &'static str {
        match self {
            Behaviour::Ignore => "ignore",
            Behaviour::Ascend => "ascend",
            Behaviour::Descend => "descend",
            Behaviour::Left => "left",
            Behaviour::Right => "right",
            Behaviour::Forward => "forward",
            Behaviour::Back => "back",
            Behaviour::TurnLeft => "turn_left",
            Behaviour::TurnRight => "turn_right",
            Behaviour::Level => "level",
            Behaviour::Approach => "approach",
            Behaviour::Follow => "follow",
        }
    }

    /// True for behaviours that can command thrust.
    pub fn moves(self) -> bool {
        !matches!(self, Behaviour::Ignore | Behaviour::Level)
    }

    /// For the timed open-loop motions: the wrench and how long it lasts. `None` for the others.
    pub fn timed_motion(self, m: &MotionConfig) -> Option<(Wrench, f64)> {
        let (ax, v, secs) = match self {
            Behaviour::Ascend => (axis::HEAVE, m.vertical_speed, m.vertical_s),
            Behaviour::Descend => (axis::HEAVE, -m.vertical_speed, m.vertical_s),
            Behaviour::Left => (axis::SWAY, -m.lateral_speed, m.lateral_s),
            Behaviour::Right => (axis::SWAY, m.lateral_speed, m.lateral_s),
            Behaviour::Forward => (axis::SURGE, m.surge_speed, m.surge_s),
            Behaviour::Back => (axis::SURGE, -m.surge_speed, m.surge_s),
            Behaviour::TurnLeft => (axis::YAW, -m.turn_rate, m.turn_s),
            Behaviour::TurnRight => (axis::YAW, m.turn_rate, m.turn_s),
            _ => return None,
        };
        let mut w = Wrench::zeros();
        w[ax] = v;
        Some((w, secs))
    }
}

impl std::fmt::Display for Behaviour {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}
