//! Wrench setpoints to ArduSub MANUAL_CONTROL sticks.
//!
//! ArduSub reads MANUAL_CONTROL as a joystick: `x` forward, `y` right, `r` yaw clockwise, each in
//! [-1000, 1000] with 0 neutral, and `z` (throttle, up +) in [0, 1000] with **500** neutral. In ALT_HOLD `z`
//! asks for a climb rate, with a dead zone around 500 (`THR_DZ`); [`super::heave`] models that from the
//! vehicle's own parameters, and a heave request maps to the `z` whose climb rate is the asked fraction of
//! the full-stick rate (or of `heave_full_scale_cms`), never inside the dead zone.
//! Roll and pitch are not sent: MANUAL_CONTROL without the message extensions has no roll/pitch axes, and
//! a BlueROV2 in its usual frame does not actuate them.

use diverlink_fsm::command::axis;
use diverlink_fsm::{Command, Wrench};
use mavlink::dialects::ardupilotmega::MANUAL_CONTROL_DATA;
use serde::{Deserialize, Serialize};

use super::LinkError;
use super::heave::ThrottleParams;
pub use super::heave::Z_NEUTRAL;
/// Heave magnitudes below this are treated as zero (the mission's rate limiter leaves tiny residues).
const HEAVE_EPSILON: f64 = 1e-3;

/// How wrench axes become stick values.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControlMap {
    /// Multiplies every axis before mapping, in (0, 1]: a second speed cap on top of the mission's.
    pub scale: f64,
    /// A fixed dead zone in z units (0..500) instead of the vehicle's: a non-zero heave maps to
    /// `500 ± (dead_zone + |heave| * (500 - dead_zone))`. `Some(0)` is a linear map (MANUAL, STABILIZE).
    /// `None` (the default): the `z` comes from ArduSub's throttle model with [`ControlMap::vehicle`].
    pub heave_dead_zone: Option<i16>,
    /// The climb rate, cm/s, that a heave of 1.0 asks for (capped at what the vehicle's full stick
    /// gives). `None` (the default): 1.0 is a full stick, so heave is a fraction of the vehicle's fastest.
    pub heave_full_scale_cms: Option<f64>,
    /// The vehicle's throttle parameters. [`super::Link::control_map`] fills them in from the vehicle;
    /// the default is ArduSub's defaults.
    pub vehicle: ThrottleParams,
}

impl Default for ControlMap {
    fn default() -> Self {
        ControlMap {
            scale: 1.0,
            heave_dead_zone: None,
            heave_full_scale_cms: None,
            vehicle: ThrottleParams::default(),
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
        if let Some(dz) = self.heave_dead_zone
            && !(0..500).contains(&dz)
        {
            return Err(LinkError::Option {
                field: "control.heave_dead_zone",
                reason: format!("must be in 0..500 (z units), found {dz}"),
            });
        }
        if let Some(fs) = self.heave_full_scale_cms
            && !(fs.is_finite() && fs > 0.0 && fs <= 1000.0)
        {
            return Err(LinkError::Option {
                field: "control.heave_full_scale_cms",
                reason: format!("must be in (0, 1000] cm/s, found {fs}"),
            });
        }
        Ok(())
    }

    /// How far from 500 a heave of magnitude `h` (in (0, 1], after `scale`) puts `z`, up or down.
    fn heave_offset(&self, h: f64, up: bool) -> i16 {
        if let Some(dz) = self.heave_dead_zone {
            let dz = f64::from(dz);
            return (dz + h * (f64::from(Z_NEUTRAL) - dz)).round().min(500.0) as i16;
        }
        let max = self.vehicle.max_speed_cms(up);
        let want = match self.heave_full_scale_cms {
            Some(fs) => (h * fs).min(max),
            None => h * max,
        };
        if max <= 0.0 {
            // No z moves the vehicle that way (a dead zone wider than the stick): neutral, not a full
            // stick that would be raw throttle if the vehicle were not in ALT_HOLD.
            return 0;
        }
        if want >= max {
            // The fastest there is: the full stick (smaller offsets may reach it already, through the
            // joystick's truncations; the full stick does on any vehicle).
            return Z_NEUTRAL;
        }
        self.vehicle.offset_for_speed(want, up).unwrap_or(0)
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
        // z is set explicitly: MANUAL_CONTROL_DATA::default() has z = 0, which is full down on ArduSub. The
        // extension fields (second button set, pitch/roll, aux axes) stay zero: not enabled.
        MANUAL_CONTROL_DATA {
            x: self.x,
            y: self.y,
            z: self.z,
            r: self.r,
            buttons: 0,
            target,
            ..MANUAL_CONTROL_DATA::default()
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
    } else if heave > 0.0 {
        Z_NEUTRAL + map.heave_offset(heave, true)
    } else {
        Z_NEUTRAL - map.heave_offset(-heave, false)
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

    fn z(heave: f64, map: &ControlMap) -> i16 {
        to_manual_control(&wrench(0.0, 0.0, heave, 0.0), map).z
    }

    #[test]
    fn heave_is_a_fraction_of_the_vehicles_climb_rate_outside_its_dead_zone() {
        // ArduSub defaults (see heave.rs): full stick climbs 190.5 cm/s, descends 210.5 cm/s; the dead zone
        // ends at z 695 / 307.
        let map = ControlMap::default();
        // 1.9 cm/s wants control_in 582: PWM 1579, z 698 (697 gives 581, 1.2 cm/s).
        assert_eq!(z(0.01, &map), 698);
        // 2.1 cm/s down wants control_in <= 378: PWM 1421, z 304.
        assert_eq!(z(-0.01, &map), 304);
        assert_eq!(z(1.0, &map), 1000);
        assert_eq!(z(-1.0, &map), 0);
        // 95.2 cm/s wants control_in 660; PWM 1638 gives 659, 1639 gives 661: z 848.
        assert_eq!(z(0.5, &map), 848);
        for h in [0.01, 0.2, 0.5, 0.9, -0.01, -0.3, -0.8] {
            let up = h > 0.0;
            let got = map.vehicle.climb_rate_cms(z(h, &map)).abs();
            assert!(got >= h.abs() * map.vehicle.max_speed_cms(up), "{h}: {got}");
        }
    }

    #[test]
    fn heave_in_cm_per_second_and_fixed_dead_zones() {
        let cms = ControlMap {
            heave_full_scale_cms: Some(50.0),
            ..ControlMap::default()
        };
        // 1.0 = 50 cm/s: control_in >= 580 + 50 * 420 / 500 = 622, i.e. PWM >= 1609 (1608 gives 620): z 773.
        assert_eq!(z(1.0, &cms), 773);
        assert_eq!(cms.vehicle.climb_rate_cms(773), 50.0);
        // More than the vehicle can: capped at full stick.
        let fast = ControlMap {
            heave_full_scale_cms: Some(900.0),
            ..ControlMap::default()
        };
        assert_eq!(z(1.0, &fast), 1000);
        let fixed = ControlMap {
            heave_dead_zone: Some(250),
            ..ControlMap::default()
        };
        assert_eq!(z(0.01, &fixed), 753);
        assert_eq!(z(-0.01, &fixed), 247);
        assert_eq!(z(0.5, &fixed), 875);
        let linear = ControlMap {
            heave_dead_zone: Some(0),
            ..ControlMap::default()
        };
        assert_eq!(z(0.5, &linear), 750);
    }

    #[test]
    fn a_vehicle_that_cannot_climb_gets_neutral_not_a_full_stick() {
        let map = ControlMap {
            vehicle: ThrottleParams {
                thr_dz: 400,
                gain: 0.25,
                ..ThrottleParams::default()
            },
            ..ControlMap::default()
        };
        assert_eq!(z(1.0, &map), 500);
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
                heave_dead_zone: Some(500),
                ..ControlMap::default()
            }
            .validate()
            .is_err()
        );
        assert!(
            ControlMap {
                heave_full_scale_cms: Some(f64::NAN),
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
            let map = ControlMap { scale, heave_dead_zone: Some(dz), ..ControlMap::default() };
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

        #[test]
        fn the_vehicle_model_keeps_direction_and_always_moves(h in -1.0f64..=1.0, thr_dz in 0i16..300,
                gain in 0.1f32..=1.0, thr_gain in 0.5f32..=4.0, up in 20i16..500, dn in 0i16..500) {
            let map = ControlMap {
                vehicle: ThrottleParams { thr_dz, gain, js_thr_gain: thr_gain, pilot_speed_up: up,
                    pilot_speed_dn: dn, ..ThrottleParams::default() },
                ..ControlMap::default()
            };
            let z = to_manual_control(&wrench(0.0, 0.0, h, 0.0), &map).z;
            prop_assert!((0..=1000).contains(&z));
            let rate = map.vehicle.climb_rate_cms(z);
            if h.abs() < HEAVE_EPSILON || map.vehicle.max_speed_cms(h > 0.0) == 0.0 {
                prop_assert_eq!(z, 500);
            } else {
                // Outside the dead zone, the asked way, at least the asked fraction of full speed.
                prop_assert_eq!(rate.signum(), h.signum());
                prop_assert!(rate.abs() >= h.abs() * map.vehicle.max_speed_cms(h > 0.0) - 1e-9);
            }
        }
    }
}
