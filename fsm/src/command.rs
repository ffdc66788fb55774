//! What the mission asks of the vehicle: the output side of the state machine.

use nalgebra::Vector6;
use serde::{Deserialize, Serialize};

/// A body-frame wrench setpoint, each axis normalised to [-1, 1]:
/// surge (forward +), sway (right +), heave (up +), roll, pitch, yaw (clockwise seen from above +).
pub type Wrench = Vector6<f64>;

/// Axis indices into a [`Wrench`].
pub mod axis {
    pub const SURGE: usize = 0;
    pub const SWAY: usize = 1;
    pub const HEAVE: usize = 2;
    pub const ROLL: usize = 3;
    pub const PITCH: usize = 4;
    pub const YAW: usize = 5;
}

/// One command for the vehicle link, issued every control tick.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Command {
    /// No thrust at all; the vehicle drifts (ALT_HOLD keeps depth if the autopilot is in that mode).
    Neutral,
    /// Hold depth and heading: neutral stick input with the autopilot in depth hold.
    Hold,
    /// Drive with this wrench (already saturated and rate-limited by the mission).
    Wrench { wrench: [f64; 6] },
}

impl Command {
    /// The wrench this command amounts to (zero for neutral and hold).
    pub fn wrench(&self) -> Wrench {
        match self {
            Command::Neutral | Command::Hold => Wrench::zeros(),
            Command::Wrench { wrench } => Wrench::from_row_slice(wrench),
        }
    }

    /// True when the command asks for any motion.
    pub fn is_motion(&self) -> bool {
        matches!(self, Command::Wrench { wrench } if wrench.iter().any(|v| *v != 0.0))
    }

    pub fn from_wrench(w: &Wrench) -> Command {
        let mut a = [0.0; 6];
        a.copy_from_slice(w.as_slice());
        Command::Wrench { wrench: a }
    }
}
