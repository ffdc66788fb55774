//! Wrench setpoints to ArduSub MANUAL_CONTROL sticks.
//!
//! ArduSub reads MANUAL_CONTROL as a joystick: `x` forward, `y` right, `r` yaw clockwise, each in
//! [-1000, 1000] with 0 neutral, and `z` (throttle, up +) in [0, 1000] with **500** neutral. In ALT_HOLD a
//! throttle dead zone (`THR_DZ`, 100 µs at the default gain 0.5) swallows |z - 500| <= 250, so a small heave
//! request mapped linearly would do nothing: any non-zero heave is mapped outside the dead zone instead.
//! Roll and pitch are not sent: MANUAL_CONTROL without the message extensions has no roll/pitch axes, and
//! a BlueROV2 in its usual frame does not actuate them.

use diverlink_fsm::command::axis;
use diverlink_fsm::{Command, Wrench};
use mavlink::dialects::ardupilotmega::MANUAL_CONTROL_DATA;
use serde::{Deserialize, Serialize};

use super::LinkError;

/// Throttle neutral on ArduSub.
pub const Z_NEUTRAL: i16 = 500;
/// Heave magnitudes below this are treated as zero (the mission's rate limiter leaves tiny residues).
const HEAVE_EPSILON: f64 = 1e-3;

/// How wrench axes become stick values.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControlMap {
    /// Multiplies every axis before mapping, in (0, 1]: a second speed cap on top of the mission's.
    pub scale: f64,
    /// Half-width of ArduSub's ALT_HOLD throttle dead zone in z units (0..500). A non-zero heave maps to
    /// `500 ± (dead_zone + |heave| * (500 - dead_zone))`, so the smallest request still moves the vehicle.
    /// 250 matches the defaults THR_DZ = 100 µs and JS_GAIN = 0.5; use 0 in MANUAL or STABILIZE.
    pub heave_dead_zone: i16,
}

impl Default for ControlMap {
    fn default() -> Self {
        ControlMap {
            scale: 1.0,
            heave_dead_zone: 250,
        }
    }
}

impl ControlMap {
    pub fn validate(&self) -> Result<(), LinkError> {
        if !(self.scale.is_finite() && self.scale > 0.0 && self.scale <= 1.0) {
            return Err(LinkError::Option {
                field: "control.scale",
                reason: format!("must be in (0, 1], found {}", self.scale),
            });
        }
        if !(0..500).contains(&self.heave_dead_zone) {
            return Err(LinkError::Option {
                field: "control.heave_dead_zone",
                reason: format!("must be in 0..500 (z units), found {}", self.heave_dead_zone),
            });
        }
        Ok(())
    }
}

/// Stick values in ArduSub's conventions (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct ManualControl {
    pub x: i16,
    pub y: i16,
    pub z: i16,
    pub r: i16,
}

impl ManualControl {
    /// Sticks centred: no motion, throttle at 500 (depth hold in ALT_HOLD).
    pub const NEUTRAL: ManualControl = ManualControl {
        x: 0,
        y: 0,
        z: Z_NEUTRAL,
        r: 0,
    };

    pub fn is_neutral(&self) -> bool {
        *self == Self::NEUTRAL
    }

    /// The MAVLink message for vehicle `target`, buttons released (a pressed bit would fire the
    /// vehicle's BTNn_FUNCTION, e.g. arm toggle or mode change).
    pub fn to_mavlink(&self, target: u8) -> MANUAL_CONTROL_DATA {
        // Built field by field: MANUAL_CONTROL_DATA::default() has z = 0, which is full down on ArduSub.
        MANUAL_CONTROL_DATA {
            x: self.x,
            y: self.y,
            z: self.z,
            r: self.r,
            buttons: 0,
            target,
        }
    }
}

fn stick(v: f64, scale: f64) -> i16 {
    (v.clamp(-1.0, 1.0) * scale * 1000.0).round() as i16
}

/// Map a wrench (each axis in [-1, 1]; values outside are clamped) to sticks. A wrench with any
/// non-finite value is refused as a whole: neutral, never a guess.
pub fn to_manual_control(w: &Wrench, map: &ControlMap) -> ManualControl {
    if w.iter().any(|v| !v.is_finite()) {
        return ManualControl::NEUTRAL;
    }
    let heave = w[axis::HEAVE].clamp(-1.0, 1.0) * map.scale;
    let z = if heave.abs() < HEAVE_EPSILON {
        Z_NEUTRAL
    } else {
        let dz = f64::from(map.heave_dead_zone);
        let span = f64::from(Z_NEUTRAL) - dz;
        let offset = (dz + heave.abs() * span).round().min(500.0);
        (f64::from(Z_NEUTRAL) + heave.signum() * offset) as i16
    };
    ManualControl {
        x: stick(w[axis::SURGE], map.scale),
        y: stick(w[axis::SWAY], map.scale),
        z: z.clamp(0, 1000),
        r: stick(w[axis::YAW], map.scale),
    }
}

/// The sticks for a mission command: neutral for `Neutral` and `Hold`.
pub fn for_command(c: &Command, map: &ControlMap) -> ManualControl {
    match c {
        Command::Neutral | Command::Hold => ManualControl::NEUTRAL,
        Command::Wrench { .. } => to_manual_control(&c.wrench(), map),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn wrench(surge: f64, sway: f64, heave: f64, yaw: f64) -> Wrench {
        Wrench::from_row_slice(&[surge, sway, heave, 0.0, 0.0, yaw])
    }

    #[test]
    fn zero_wrench_is_neutral_with_z_500() {
        let m = to_manual_control(&Wrench::zeros(), &ControlMap::default());
        assert_eq!(
            m,
            ManualControl {
                x: 0,
                y: 0,
                z: 500,
                r: 0
            }
        );
        let msg = m.to_mavlink(1);
        assert_eq!((msg.z, msg.buttons, msg.target), (500, 0, 1));
        assert_eq!(
            for_command(&Command::Hold, &ControlMap::default()),
            ManualControl::NEUTRAL
        );
    }

    #[test]
    fn axes_follow_ardusub_conventions() {
        let map = ControlMap::default();
        assert_eq!(to_manual_control(&wrench(0.5, 0.0, 0.0, 0.0), &map).x, 500);
        assert_eq!(to_manual_control(&wrench(0.0, -0.25, 0.0, 0.0), &map).y, -250);
        assert_eq!(to_manual_control(&wrench(0.0, 0.0, 0.0, 1.0), &map).r, 1000);
        assert_eq!(
            to_manual_control(&wrench(3.0, -3.0, 0.0, 0.0), &map),
            ManualControl {
                x: 1000,
                y: -1000,
                z: 500,
                r: 0
            }
        );
    }

    #[test]
    fn heave_skips_the_alt_hold_dead_zone() {
        let map = ControlMap::default();
        assert_eq!(to_manual_control(&wrench(0.0, 0.0, 0.01, 0.0), &map).z, 753);
        assert_eq!(to_manual_control(&wrench(0.0, 0.0, -0.01, 0.0), &map).z, 247);
        assert_eq!(to_manual_control(&wrench(0.0, 0.0, 1.0, 0.0), &map).z, 1000);
        assert_eq!(to_manual_control(&wrench(0.0, 0.0, -1.0, 0.0), &map).z, 0);
        assert_eq!(to_manual_control(&wrench(0.0, 0.0, 0.5, 0.0), &map).z, 875);
        let linear = ControlMap {
            heave_dead_zone: 0,
            ..ControlMap::default()
        };
        assert_eq!(to_manual_control(&wrench(0.0, 0.0, 0.5, 0.0), &linear).z, 750);
    }

    #[test]
    fn non_finite_wrench_is_neutral() {
        let m = to_manual_control(&wrench(f64::NAN, 0.5, 0.0, 0.0), &ControlMap::default());
        assert!(m.is_neutral());
        let m = to_manual_control(&wrench(0.0, 0.0, f64::INFINITY, 0.0), &ControlMap::default());
        assert!(m.is_neutral());
    }

    #[test]
    fn bad_maps_are_rejected() {
        assert!(
            ControlMap {
                scale: 0.0,
                ..ControlMap::default()
            }
            .validate()
            .is_err()
        );
        assert!(
            ControlMap {
                scale: 1.5,
                ..ControlMap::default()
            }
            .validate()
            .is_err()
        );
        assert!(
            ControlMap {
                heave_dead_zone: 500,
                ..ControlMap::default()
            }
            .validate()
            .is_err()
        );
        assert!(ControlMap::default().validate().is_ok());
    }

    proptest! {
        #[test]
        fn sticks_stay_in_range(v in proptest::array::uniform6(-5.0f64..5.0), scale in 0.01f64..=1.0,
                                dz in 0i16..500) {
            let map = ControlMap { scale, heave_dead_zone: dz };
            let m = to_manual_control(&Wrench::from_row_slice(&v), &map);
            prop_assert!((-1000..=1000).contains(&m.x));
            prop_assert!((-1000..=1000).contains(&m.y));
            prop_assert!((-1000..=1000).contains(&m.r));
            prop_assert!((0..=1000).contains(&m.z));
            // Heave direction is kept and a request never lands inside the dead zone.
            let h = v[axis::HEAVE].clamp(-1.0, 1.0) * scale;
            if h.abs() >= HEAVE_EPSILON {
                prop_assert!((m.z - 500).abs() >= dz);
                prop_assert_eq!((m.z - 500).signum(), h.signum() as i16);
            } else {
                prop_assert_eq!(m.z, 500);
            }
        }
    }
}
