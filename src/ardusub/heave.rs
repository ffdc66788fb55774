//! ArduSub's throttle path: from a MANUAL_CONTROL `z` to the climb rate ALT_HOLD asks its depth controller
//! for, computed the way ArduSub computes it (same order of operations, same integer truncations), so that
//! the link can choose the `z` for a climb rate instead of guessing stick units.
//!
//! The chain, in ArduSub's source (ArduPilot `ArduSub/`):
//!
//! 1. `joystick.cpp`, `Sub::transform_manual_control_to_rc_override`: throttle PWM
//!    `= constrain_int16(z · s + (1500 − 500 · s), 1100, 1900)` with `s = 0.8 · gain · JS_THR_GAIN`
//!    (float, truncated to int16; the base `1500 − 500 · s` is truncated on its own first).
//! 2. `libraries/RC_Channel/RC_Channel.cpp`, `RC_Channel::pwm_to_range_dz` on the throttle channel, which
//!    `radio.cpp` `Sub::init_rc_in` sets to a range of 1000 with a default dead zone of 30: `control_in
//!    = 1000 · (pwm − (RC3_MIN + RC3_DZ)) / (RC3_MAX − (RC3_MIN + RC3_DZ))` (integer division), and
//!    `RC_Channel::get_control_mid` gives the same map of the midpoint `(RC3_MIN + RC3_MAX) / 2`.
//! 3. `Attitude.cpp`, `Sub::get_pilot_desired_climb_rate`: no climb within `mid ± THR_DZ` (THR_DZ is
//!    compared with `control_in`, i.e. in the channel's 0..1000 units, whatever its parameter doc says);
//!    above, `PILOT_SPEED_UP · (c − top) / (1000 − top)`; below, `speed_dn · (c − bottom) / bottom`, with
//!    `speed_dn = PILOT_SPEED_DN`, or `PILOT_SPEED_UP` when that is 0 (`Sub::get_pilot_speed_dn`).
//! 4. `mode_althold.cpp`, `ModeAlthold::control_depth`: the rate is constrained to
//!    `[−speed_dn, PILOT_SPEED_UP]` and handed to the position controller, which ramps to it at
//!    `PILOT_ACCEL_Z` (`ModeAlthold::init` / `run_pre`).
//!
//! The gain is the joystick gain in effect. ArduSub starts it from `JS_GAIN_DEFAULT` (within
//! `JS_GAIN_MIN..JS_GAIN_MAX`, `joystick.cpp` `Sub::init_joystick`) and changes it only on gain buttons,
//! which DiverLink never presses; a pilot's joystick can, and that is not a parameter. Recent ArduSub
//! reports it as NAMED_VALUE_FLOAT `PilotGain`; the link uses that when the vehicle sends it.
//!
//! Assumed: the throttle is RC channel 3 (`RCMAP_THROTTLE` = 3) and not reversed (`RC3_REVERSED` = 0).

use serde::{Deserialize, Serialize};

/// Throttle neutral on ArduSub.
pub const Z_NEUTRAL: i16 = 500;

/// The vehicle parameters that decide what a `z` does in ALT_HOLD. [`Default`] is ArduSub's defaults.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ThrottleParams {
    /// `THR_DZ`: half-width of the dead zone around mid throttle, in throttle-channel units (0..1000).
    pub thr_dz: i16,
    /// The joystick gain in effect (0.1..1).
    pub gain: f32,
    /// `JS_THR_GAIN`: extra gain on the throttle axis.
    pub js_thr_gain: f32,
    /// `PILOT_SPEED_UP`, cm/s: the climb rate at full up stick (before the joystick's own range runs out).
    pub pilot_speed_up: i16,
    /// `PILOT_SPEED_DN`, cm/s; 0 means the same as `pilot_speed_up`.
    pub pilot_speed_dn: i16,
    /// `PILOT_ACCEL_Z`, cm/s²: how fast the depth controller reaches the asked rate (reported, not used
    /// in the mapping).
    pub pilot_accel_z: i16,
    /// `RC3_MIN`, `RC3_MAX`, `RC3_DZ`: the throttle channel's range and bottom dead zone, µs.
    pub rc_min: i16,
    pub rc_max: i16,
    pub rc_dz: i16,
}

impl Default for ThrottleParams {
    fn default() -> Self {
        ThrottleParams {
            thr_dz: 100,
            gain: 0.5,
            js_thr_gain: 1.0,
            pilot_speed_up: 500,
            pilot_speed_dn: 0,
            pilot_accel_z: 100,
            rc_min: 1100,
            rc_max: 1900,
            rc_dz: 30,
        }
    }
}

/// `joystick.cpp` `Sub::init_joystick`: the gain ArduSub starts with.
pub fn boot_gain(default: f32, min: f32, max: f32, steps: i8) -> f32 {
    let steps = steps.max(1);
    let gain = if steps == 1 || (default < max + 0.01 && default > min - 0.01) {
        // max/min rather than clamp: clamp panics on NaN bounds, and these come off the network.
        default.max(min.min(max)).min(max.max(min))
    } else {
        min + f32::from(steps / 2 - 1) * (max - min) / f32::from(steps - 1)
    };
    gain.clamp(0.1, 1.0)
}

impl ThrottleParams {
    /// Reasons these parameters cannot drive the model (ArduSub would divide by zero or they are not
    /// numbers); `None` when they are usable.
    pub fn problem(&self) -> Option<String> {
        let low = i32::from(self.rc_min) + i32::from(self.rc_dz);
        if i32::from(self.rc_max) <= low || self.rc_min < 800 || self.rc_max > 2200 || self.rc_dz < 0 {
            return Some(format!(
                "RC3_MIN {} / RC3_MAX {} / RC3_DZ {} leave no throttle range",
                self.rc_min, self.rc_max, self.rc_dz
            ));
        }
        if !(self.gain.is_finite() && self.js_thr_gain.is_finite() && self.js_thr_gain > 0.0) {
            return Some(format!(
                "joystick gain {} / JS_THR_GAIN {} are not usable",
                self.gain, self.js_thr_gain
            ));
        }
        if self.pilot_speed_up <= 0 {
            return Some(format!("PILOT_SPEED_UP {} is not positive", self.pilot_speed_up));
        }
        None
    }

    /// Step 1: the throttle PWM ArduSub makes of `z`.
    pub fn pwm(&self, z: i16) -> i16 {
        let gain = self.gain.clamp(0.1, 1.0);
        let scale = (0.8 * f64::from(gain) * f64::from(self.js_thr_gain)) as f32;
        let base = (1500.0 - 500.0 * scale) as i16;
        let v = f32::from(z) * scale + f32::from(base);
        (v as i16).clamp(1100, 1900)
    }

    fn trim_low(&self) -> i32 {
        i32::from(self.rc_min) + i32::from(self.rc_dz)
    }

    /// Step 2: the throttle channel's `control_in` (0..1000) for a PWM.
    pub fn control_in(&self, pwm: i16) -> i32 {
        let r = i32::from(pwm.clamp(self.rc_min, self.rc_max));
        let low = self.trim_low();
        if r > low {
            1000 * (r - low) / (i32::from(self.rc_max) - low)
        } else {
            0
        }
    }

    /// `RC_Channel::get_control_mid`.
    pub fn control_mid(&self) -> i32 {
        let r = (i32::from(self.rc_min) + i32::from(self.rc_max)) / 2;
        let low = self.trim_low();
        1000 * (r - low) / (i32::from(self.rc_max) - low)
    }

    fn speed_dn(&self) -> f32 {
        if self.pilot_speed_dn == 0 {
            f32::from(self.pilot_speed_up.unsigned_abs())
        } else {
            f32::from(self.pilot_speed_dn.unsigned_abs())
        }
    }

    /// Steps 1–4: the climb rate (cm/s, up +) ALT_HOLD asks for while it receives `z`. 0 when the
    /// parameters are unusable ([`ThrottleParams::problem`]).
    pub fn climb_rate_cms(&self, z: i16) -> f64 {
        if self.problem().is_some() {
            return 0.0;
        }
        let c = (self.control_in(self.pwm(z)) as f32).clamp(0.0, 1000.0);
        let mid = self.control_mid() as f32;
        let dz = f32::from(self.thr_dz.clamp(0, 400));
        let (top, bottom) = (mid + dz, mid - dz);
        let up = f32::from(self.pilot_speed_up);
        let dn = self.speed_dn();
        let rate = if c < bottom {
            dn * (c - bottom) / bottom
        } else if c > top {
            up * (c - top) / (1000.0 - top)
        } else {
            0.0
        };
        f64::from(rate.clamp(-dn, up))
    }

    /// |climb rate| at `500 ± offset` (`up` picks the sign).
    fn speed_at(&self, offset: i16, up: bool) -> f64 {
        let z = if up {
            Z_NEUTRAL + offset
        } else {
            Z_NEUTRAL - offset
        };
        let r = self.climb_rate_cms(z);
        if up { r.max(0.0) } else { (-r).max(0.0) }
    }

    /// The fastest climb (`up`) or descent the vehicle allows from a full stick, cm/s (≥ 0).
    pub fn max_speed_cms(&self, up: bool) -> f64 {
        self.speed_at(Z_NEUTRAL, up)
    }

    /// The smallest offset from 500 that makes the vehicle climb (`up`) or descend at least `speed` cm/s,
    /// or `None` when even a full stick is slower (including a dead zone that swallows the whole stick).
    pub fn offset_for_speed(&self, speed: f64, up: bool) -> Option<i16> {
        let speed = if speed.is_finite() {
            speed.max(f64::MIN_POSITIVE)
        } else {
            return None;
        };
        if self.speed_at(Z_NEUTRAL, up) < speed {
            return None;
        }
        // The speed never falls as the offset grows (every step above is monotonic), so bisect.
        let (mut lo, mut hi) = (0i16, Z_NEUTRAL);
        while hi - lo > 1 {
            let mid = lo + (hi - lo) / 2;
            if self.speed_at(mid, up) >= speed {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        Some(hi)
    }

    /// The smallest offset from 500 that moves the vehicle at all (the dead zone's edge), if any.
    pub fn dead_zone_edge(&self, up: bool) -> Option<i16> {
        self.offset_for_speed(f64::MIN_POSITIVE, up)
    }
}

impl std::fmt::Display for ThrottleParams {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let edge = |up| {
            self.dead_zone_edge(up)
                .map_or("none".to_string(), |k| k.to_string())
        };
        write!(
            f,
            "THR_DZ {} gain {} JS_THR_GAIN {} PILOT_SPEED_UP {} cm/s PILOT_SPEED_DN {} cm/s RC3 {}..{} dz {}: \
             dead zone ±{}/{} z, full stick {:.0}/{:.0} cm/s up/down",
            self.thr_dz,
            self.gain,
            self.js_thr_gain,
            self.pilot_speed_up,
            self.pilot_speed_dn,
            self.rc_min,
            self.rc_max,
            self.rc_dz,
            edge(true),
            edge(false),
            self.max_speed_cms(true),
            self.max_speed_cms(false),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_follow_ardusub_arithmetic() {
        let p = ThrottleParams::default();
        // s = 0.4: base 1300, z 1000 -> 1700 µs, z 0 -> 1300 µs, z 500 -> 1500 µs.
        assert_eq!((p.pwm(1000), p.pwm(0), p.pwm(500)), (1700, 1300, 1500));
        // Range 1130..1900 (RC3_DZ 30): mid 1000 * 370 / 770 = 480.
        assert_eq!(p.control_mid(), 480);
        assert_eq!(p.control_in(1500), 480);
        assert_eq!(p.control_in(1700), 740);
        // Full up: 500 * (740 - 580) / 420 = 190.48 cm/s; full down: 500 * (220 - 380) / 380 = -210.5.
        assert!((p.climb_rate_cms(1000) - 190.476).abs() < 0.01);
        assert!((p.climb_rate_cms(0) + 210.526).abs() < 0.01);
        assert_eq!(p.climb_rate_cms(500), 0.0);
        // The first z that climbs: control_in must exceed 580, i.e. PWM >= 1578, i.e. z >= 695.
        assert_eq!(p.dead_zone_edge(true), Some(195));
        assert!(p.climb_rate_cms(694) == 0.0 && p.climb_rate_cms(695) > 0.0);
        // Below: control_in < 380 needs PWM <= 1422 (1000 * 292 / 770 = 379), i.e. z <= 307.
        assert_eq!(p.dead_zone_edge(false), Some(193));
        assert!(p.climb_rate_cms(308) == 0.0 && p.climb_rate_cms(307) < 0.0);
    }

    #[test]
    fn offsets_reach_the_asked_speed_and_no_smaller_offset_does() {
        let p = ThrottleParams {
            thr_dz: 150,
            gain: 0.8,
            js_thr_gain: 1.5,
            pilot_speed_up: 200,
            pilot_speed_dn: 80,
            ..ThrottleParams::default()
        };
        for up in [true, false] {
            let max = p.max_speed_cms(up);
            assert!(max > 0.0);
            for speed in [0.5, 10.0, max / 2.0, max] {
                let k = p.offset_for_speed(speed, up).expect("reachable");
                assert!(p.speed_at(k, up) >= speed, "{speed} {up} {k}");
                assert!(p.speed_at(k - 1, up) < speed, "{speed} {up} {k}");
            }
            assert_eq!(p.offset_for_speed(max + 1.0, up), None);
        }
        // PILOT_SPEED_DN caps the descent.
        assert!(p.max_speed_cms(false) <= 80.0);
    }

    #[test]
    fn a_dead_zone_wider_than_the_stick_never_moves() {
        let p = ThrottleParams {
            thr_dz: 400,
            gain: 0.25,
            ..ThrottleParams::default()
        };
        assert_eq!(p.max_speed_cms(true), 0.0);
        assert_eq!(p.dead_zone_edge(true), None);
        let broken = ThrottleParams {
            rc_max: 1100,
            ..ThrottleParams::default()
        };
        assert!(broken.problem().is_some());
        assert_eq!(broken.climb_rate_cms(1000), 0.0);
    }

    #[test]
    fn boot_gain_as_init_joystick() {
        assert_eq!(boot_gain(0.5, 0.25, 1.0, 4), 0.5);
        // Outside [min, max] with several steps: min + (steps / 2 - 1) * (max - min) / (steps - 1).
        assert!((boot_gain(0.1, 0.25, 1.0, 4) - 0.5).abs() < 1e-6);
        // One step: JS_GAIN_DEFAULT, constrained to [min, max].
        assert_eq!(boot_gain(0.1, 0.25, 1.0, 1), 0.25);
    }
}
