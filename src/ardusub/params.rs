//! The vehicle parameters the link reads after the first HEARTBEAT (PARAM_REQUEST_READ, answered by
//! PARAM_VALUE) to know what a throttle stick does in ALT_HOLD ([`super::heave`]), with ArduSub's
//! documented defaults for those the vehicle does not answer.
//!
//! ArduPilot sends every parameter as a float in `param_value`, whatever its type, so the value is read
//! as is. A value outside the range ArduSub's `Parameters.cpp` documents is not used (the default is,
//! and the refusal shows in the status).

use serde::{Deserialize, Serialize};

use super::heave::{ThrottleParams, boot_gain};

/// Name, default and accepted range of every parameter read.
const PARAMS: [(&str, f32, f32, f32); 12] = [
    ("THR_DZ", 100.0, 0.0, 400.0),
    ("JS_GAIN_DEFAULT", 0.5, 0.1, 1.0),
    ("JS_GAIN_MIN", 0.25, 0.1, 0.8),
    ("JS_GAIN_MAX", 1.0, 0.2, 1.0),
    ("JS_GAIN_STEPS", 4.0, 1.0, 10.0),
    ("JS_THR_GAIN", 1.0, 0.5, 4.0),
    ("PILOT_SPEED_UP", 500.0, 1.0, 1000.0),
    ("PILOT_SPEED_DN", 0.0, 0.0, 1000.0),
    ("PILOT_ACCEL_Z", 100.0, 1.0, 1000.0),
    ("RC3_MIN", 1100.0, 800.0, 2200.0),
    ("RC3_MAX", 1900.0, 800.0, 2200.0),
    ("RC3_DZ", 30.0, 0.0, 200.0),
];

/// The names the link asks for.
pub fn names() -> impl Iterator<Item = &'static str> {
    PARAMS.iter().map(|p| p.0)
}

/// Where the reading stands.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ParamsState {
    /// Not asked yet (no vehicle seen) or still asking.
    #[default]
    Reading,
    /// Every parameter answered.
    Complete,
    /// `param_timeout` passed with some unanswered: those use their defaults.
    TimedOut,
}

/// What the vehicle answered, one value per parameter (`None`: not answered, or refused as out of
/// range), plus the joystick gain in effect when the vehicle reports it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct VehicleParams {
    pub state: ParamsState,
    /// In the order of [`names`].
    pub values: [Option<f32>; 12],
    /// Parameters answered with a value outside the documented range (bit i = `names()` index i).
    pub refused: u16,
    /// NAMED_VALUE_FLOAT `PilotGain` (recent ArduSub): the current joystick gain.
    pub pilot_gain: Option<f32>,
}

impl VehicleParams {
    /// Record a PARAM_VALUE. Returns whether it was one of ours.
    pub fn set(&mut self, name: &str, value: f32) -> bool {
        let Some(i) = PARAMS.iter().position(|p| p.0 == name) else {
            return false;
        };
        let (_, _, lo, hi) = PARAMS[i];
        if value.is_finite() && (lo..=hi).contains(&value) {
            self.values[i] = Some(value);
            self.refused &= !(1 << i);
        } else {
            self.values[i] = None;
            self.refused |= 1 << i;
        }
        if self.values.iter().all(Option::is_some) {
            self.state = ParamsState::Complete;
        }
        true
    }

    /// The names not (usably) answered yet.
    pub fn missing(&self) -> impl Iterator<Item = &'static str> + '_ {
        PARAMS
            .iter()
            .zip(&self.values)
            .filter(|(_, v)| v.is_none())
            .map(|(p, _)| p.0)
    }

    pub fn settled(&self) -> bool {
        self.state != ParamsState::Reading
    }

    fn get(&self, name: &str) -> f32 {
        let i = PARAMS
            .iter()
            .position(|p| p.0 == name)
            .expect("a name from PARAMS");
        self.values[i].unwrap_or(PARAMS[i].1)
    }

    /// The throttle model's inputs: answered values, defaults for the rest.
    pub fn throttle(&self) -> ThrottleParams {
        let int = |name| self.get(name).round() as i16;
        let gain = self.pilot_gain.filter(|g| g.is_finite()).unwrap_or_else(|| {
            boot_gain(
                self.get("JS_GAIN_DEFAULT"),
                self.get("JS_GAIN_MIN"),
                self.get("JS_GAIN_MAX"),
                self.get("JS_GAIN_STEPS").round() as i8,
            )
        });
        ThrottleParams {
            thr_dz: int("THR_DZ"),
            gain,
            js_thr_gain: self.get("JS_THR_GAIN"),
            pilot_speed_up: int("PILOT_SPEED_UP"),
            pilot_speed_dn: int("PILOT_SPEED_DN"),
            pilot_accel_z: int("PILOT_ACCEL_Z"),
            rc_min: int("RC3_MIN"),
            rc_max: int("RC3_MAX"),
            rc_dz: int("RC3_DZ"),
        }
    }

    /// One line for logs: where the numbers came from.
    pub fn describe(&self) -> String {
        let missing: Vec<&str> = self.missing().collect();
        let source = match (self.state, missing.is_empty()) {
            (_, true) => "read from the vehicle".to_string(),
            (ParamsState::Reading, false) => format!("still reading {}", missing.join(", ")),
            (_, false) => format!(
                "ArduSub defaults for {} (no usable PARAM_VALUE)",
                missing.join(", ")
            ),
        };
        let gain = match self.pilot_gain {
            Some(_) => "gain from PilotGain",
            None => "gain assumed at its boot value",
        };
        format!("{}; {source}; {gain}", self.throttle())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unanswered_parameters_are_ardusub_defaults() {
        let p = VehicleParams::default();
        assert_eq!(p.throttle(), ThrottleParams::default());
        assert_eq!(p.missing().count(), 12);
        assert!(p.describe().contains("still reading THR_DZ"));
    }

    #[test]
    fn answers_are_used_and_out_of_range_ones_refused() {
        let mut p = VehicleParams::default();
        assert!(p.set("THR_DZ", 150.0));
        assert!(p.set("JS_THR_GAIN", 9.0), "ours, though refused");
        assert!(!p.set("FS_GCS_ENABLE", 2.0));
        assert_eq!(p.throttle().thr_dz, 150);
        assert_eq!(p.throttle().js_thr_gain, 1.0);
        assert_eq!(p.refused, 1 << 5);
        for name in names() {
            if name != "JS_THR_GAIN" {
                p.set(name, PARAMS.iter().find(|q| q.0 == name).unwrap().1);
            }
        }
        assert_eq!(p.state, ParamsState::Reading);
        p.set("JS_THR_GAIN", 2.0);
        assert_eq!(p.state, ParamsState::Complete);
        assert_eq!(p.refused, 0);
        assert!(p.describe().contains("read from the vehicle"), "{}", p.describe());
    }

    #[test]
    fn pilot_gain_wins_over_the_boot_gain() {
        let mut p = VehicleParams::default();
        p.set("JS_GAIN_DEFAULT", 0.8);
        assert_eq!(p.throttle().gain, 0.8);
        p.pilot_gain = Some(0.3);
        assert_eq!(p.throttle().gain, 0.3);
    }
}
