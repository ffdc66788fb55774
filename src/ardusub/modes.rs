//! ArduSub flight modes: the `custom_mode` numbers of the vehicle's HEARTBEAT (`SUB_MODE` in the
//! ardupilotmega dialect).

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// An ArduSub flight mode. The link sets only the modes DiverLink needs; the others are recognised when
/// the vehicle reports them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "SCREAMING_SNAKE_CASE")]
pub enum Mode {
    Stabilize,
    Acro,
    /// Depth hold (needs a depth sensor): neutral sticks hold depth and heading. DiverLink's working mode.
    AltHold,
    Auto,
    Guided,
    Circle,
    Surface,
    PosHold,
    /// Motors follow the sticks with no stabilisation; ArduSub boots in this mode.
    Manual,
    MotorDetect,
    SurfTrak,
}

impl Mode {
    const ALL: [Mode; 11] = [
        Mode::Stabilize,
        Mode::Acro,
        Mode::AltHold,
        Mode::Auto,
        Mode::Guided,
        Mode::Circle,
        Mode::Surface,
        Mode::PosHold,
        Mode::Manual,
        Mode::MotorDetect,
        Mode::SurfTrak,
    ];

    /// The `custom_mode` number (ArduSub `mode.h`).
    pub fn number(self) -> u32 {
        match self {
            Mode::Stabilize => 0,
            Mode::Acro => 1,
            Mode::AltHold => 2,
            Mode::Auto => 3,
            Mode::Guided => 4,
            Mode::Circle => 7,
            Mode::Surface => 9,
            Mode::PosHold => 16,
            Mode::Manual => 19,
            Mode::MotorDetect => 20,
            Mode::SurfTrak => 21,
        }
    }

    pub fn from_number(n: u32) -> Option<Mode> {
        Self::ALL.into_iter().find(|m| m.number() == n)
    }

    /// The name ArduSub and QGroundControl use (`ALT_HOLD`).
    pub fn name(self) -> &'static str {
        match self {
            Mode::Stabilize => "STABILIZE",
            Mode::Acro => "ACRO",
            Mode::AltHold => "ALT_HOLD",
            Mode::Auto => "AUTO",
            Mode::Guided => "GUIDED",
            Mode::Circle => "CIRCLE",
            Mode::Surface => "SURFACE",
            Mode::PosHold => "POSHOLD",
            Mode::Manual => "MANUAL",
            Mode::MotorDetect => "MOTOR_DETECT",
            Mode::SurfTrak => "SURFTRAK",
        }
    }

    /// A readable name for a reported `custom_mode`, including numbers ArduSub does not define.
    pub fn describe(custom_mode: u32) -> String {
        match Mode::from_number(custom_mode) {
            Some(m) => format!("{} ({custom_mode})", m.name()),
            None => format!("unknown mode {custom_mode}"),
        }
    }
}

impl fmt::Display for Mode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A mode name that ArduSub does not have.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "unknown ArduSub mode {0:?}; known: STABILIZE, ACRO, ALT_HOLD (DEPTH_HOLD), AUTO, GUIDED, CIRCLE, \
     SURFACE, POSHOLD, MANUAL, MOTOR_DETECT, SURFTRAK, or a custom_mode number"
)]
pub struct UnknownMode(pub String);

impl FromStr for Mode {
    type Err = UnknownMode;

    /// Case, `-` and `_` are ignored; `DEPTH_HOLD` is accepted for ALT_HOLD, and a bare number is a
    /// `custom_mode`.
    fn from_str(s: &str) -> Result<Mode, UnknownMode> {
        let key: String = s
            .trim()
            .chars()
            .filter(|c| !matches!(c, '_' | '-' | ' '))
            .flat_map(char::to_uppercase)
            .collect();
        if let Ok(n) = key.parse::<u32>() {
            return Mode::from_number(n).ok_or_else(|| UnknownMode(s.to_string()));
        }
        let alias = match key.as_str() {
            "DEPTHHOLD" => Some(Mode::AltHold),
            _ => None,
        };
        alias
            .or_else(|| Self::ALL.into_iter().find(|m| m.name().replace('_', "") == key))
            .ok_or_else(|| UnknownMode(s.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_round_trip_and_match_the_dialect() {
        use mavlink::dialects::ardupilotmega::SubMode;
        for m in Mode::ALL {
            assert_eq!(Mode::from_number(m.number()), Some(m));
            assert_eq!(m.name().parse::<Mode>().unwrap(), m);
        }
        assert_eq!(Mode::AltHold.number(), SubMode::SUB_MODE_ALT_HOLD as u32);
        assert_eq!(Mode::Manual.number(), SubMode::SUB_MODE_MANUAL as u32);
        assert_eq!(Mode::Surface.number(), SubMode::SUB_MODE_SURFACE as u32);
        assert_eq!(Mode::Stabilize.number(), SubMode::SUB_MODE_STABILIZE as u32);
        assert_eq!(Mode::from_number(5), None);
    }

    #[test]
    fn names_parse_leniently() {
        assert_eq!("alt-hold".parse::<Mode>().unwrap(), Mode::AltHold);
        assert_eq!("depth_hold".parse::<Mode>().unwrap(), Mode::AltHold);
        assert_eq!("19".parse::<Mode>().unwrap(), Mode::Manual);
        let err = "HOVER".parse::<Mode>().unwrap_err().to_string();
        assert!(err.contains("HOVER") && err.contains("ALT_HOLD"), "{err}");
        assert!("5".parse::<Mode>().is_err());
        assert_eq!(Mode::describe(2), "ALT_HOLD (2)");
        assert_eq!(Mode::describe(99), "unknown mode 99");
    }
}
