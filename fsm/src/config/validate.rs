//! Validation of a parsed [`MissionConfig`]: ranges and the relations between fields.

use std::collections::BTreeMap;

use super::{Axes, ConfigError, MissionConfig, invalid};
use crate::behaviour::Behaviour;
use crate::gesture::Gesture;

/// Highest `stop.min_confidence`: above it a recogniser's honest but unsure STOP would be thrown away.
const STOP_MAX_CONFIDENCE: f64 = 0.9;
/// Most decisions a STOP may have to persist (about a third of a second at 30 decisions a second).
const STOP_MAX_PERSISTENCE: u32 = 10;
/// Longest open-loop motion or hold a single gesture may command.
const MOTION_MAX_S: f64 = 30.0;

impl MissionConfig {
    /// Every check the loader makes; the error names the offending key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let i = &self.inputs;
        range("inputs.decision_timeout_s", i.decision_timeout_s, 0.01, 60.0)?;
        range("inputs.diver_timeout_s", i.diver_timeout_s, 0.01, 60.0)?;
        range("inputs.vehicle_timeout_s", i.vehicle_timeout_s, 0.01, 60.0)?;
        range("inputs.tick_timeout_s", i.tick_timeout_s, 0.01, 60.0)?;

        range(
            "decisions.min_confidence",
            self.decisions.min_confidence as f64,
            0.0,
            1.0,
        )?;
        count("decisions.persistence", self.decisions.persistence)?;
        // STOP must stay effective: never harder to accept than a gesture that starts motion.
        range(
            "stop.min_confidence",
            self.stop.min_confidence as f64,
            0.0,
            STOP_MAX_CONFIDENCE,
        )?;
        if self.stop.min_confidence > self.decisions.min_confidence {
            return Err(invalid(
                "stop.min_confidence",
                format!(
                    "({}) must be at most decisions.min_confidence ({}): STOP may not be harder to accept than any other gesture",
                    self.stop.min_confidence, self.decisions.min_confidence
                ),
            ));
        }
        if !(1..=STOP_MAX_PERSISTENCE).contains(&self.stop.persistence) {
            return Err(invalid(
                "stop.persistence",
                format!(
                    "is {}, expected 1..={STOP_MAX_PERSISTENCE}",
                    self.stop.persistence
                ),
            ));
        }
        if self.stop.persistence > self.decisions.persistence {
            return Err(invalid(
                "stop.persistence",
                format!(
                    "({}) must be at most decisions.persistence ({}): STOP may not need a longer run than any other gesture",
                    self.stop.persistence, self.decisions.persistence
                ),
            ));
        }
        if self.stop.resume_gesture == Gesture::Stop {
            return Err(invalid(
                "stop.resume_gesture",
                "cannot be STOP (use NONE to disable resuming)",
            ));
        }

        let l = &self.limits;
        range("limits.speed_cap", l.speed_cap, 0.0, 1.0)?;
        for (n, v) in Axes::NAMES.iter().zip(l.max.to_array()) {
            range(&format!("limits.max.{n}"), v, 0.0, 1.0)?;
        }
        for (n, v) in Axes::NAMES.iter().zip(l.rate.to_array()) {
            range(&format!("limits.rate.{n}"), v, 1e-3, 100.0)?;
        }

        range("search.yaw_rate", self.search.yaw_rate, -1.0, 1.0)?;
        if self.search.yaw_rate == 0.0 {
            return Err(invalid(
                "search.yaw_rate",
                "must not be 0 (the search would never turn)",
            ));
        }
        count("search.acquire_count", self.search.acquire_count)?;
        range("search.timeout_s", self.search.timeout_s, 1.0, 600.0)?;
        range("approach.timeout_s", self.approach.timeout_s, 1.0, 300.0)?;

        let f = &self.follow;
        range("follow.target_size", f.target_size, 0.01, 1.0)?;
        range("follow.standoff_size", f.standoff_size, 0.01, 1.0)?;
        if f.target_size >= f.standoff_size {
            return Err(invalid(
                "follow.target_size",
                format!(
                    "({}) must be smaller than follow.standoff_size ({})",
                    f.target_size, f.standoff_size
                ),
            ));
        }
        range("approach.engage_size", self.approach.engage_size, 0.01, 1.0)?;
        // Approach closes on follow.target_size and stops inside the surge dead zone: the engage size must
        // lie before that point, or the approach would stall short of engaging.
        let reachable = f.target_size * (1.0 - f.deadzone_surge);
        if self.approach.engage_size > reachable {
            return Err(invalid(
                "approach.engage_size",
                format!(
                    "({}) must be at most follow.target_size * (1 - follow.deadzone_surge) = {reachable:.4}",
                    self.approach.engage_size
                ),
            ));
        }
        for (k, v) in [
            ("kp_surge", f.kp_surge),
            ("kp_yaw", f.kp_yaw),
            ("kp_heave", f.kp_heave),
        ] {
            range(&format!("follow.{k}"), v, 0.0, 100.0)?;
        }
        for (k, v) in [
            ("deadzone_surge", f.deadzone_surge),
            ("deadzone_yaw", f.deadzone_yaw),
            ("deadzone_heave", f.deadzone_heave),
        ] {
            range(&format!("follow.{k}"), v, 0.0, 0.5)?;
        }
        range("follow.max_backoff", f.max_backoff, 0.0, 1.0)?;
        range("follow.give_up_s", f.give_up_s, 0.0, 60.0)?;
        range("follow.max_s", f.max_s, 1.0, 3600.0)?;
        range("lost.hold_s", self.lost.hold_s, 0.0, 600.0)?;

        let e = &self.engaged;
        if e.confirm_gesture == Gesture::Stop {
            return Err(invalid("engaged.confirm_gesture", "cannot be STOP"));
        }
        range("engaged.confirm_timeout_s", e.confirm_timeout_s, 0.1, 600.0)?;

        let m = &self.motion;
        for (k, v) in [
            ("vertical_speed", m.vertical_speed),
            ("lateral_speed", m.lateral_speed),
            ("surge_speed", m.surge_speed),
            ("turn_rate", m.turn_rate),
        ] {
            range(&format!("motion.{k}"), v, 0.0, 1.0)?;
        }
        for (k, v) in [
            ("vertical_s", m.vertical_s),
            ("lateral_s", m.lateral_s),
            ("surge_s", m.surge_s),
            ("turn_s", m.turn_s),
            ("level_s", m.level_s),
            ("me_timeout_s", m.me_timeout_s),
        ] {
            range(&format!("motion.{k}"), v, 0.0, MOTION_MAX_S)?;
        }
        range("motion.me_size", m.me_size, 0.01, 1.0)?;
        if m.me_size > f.standoff_size {
            return Err(invalid("motion.me_size", "must not exceed follow.standoff_size"));
        }

        let mut spelled: BTreeMap<Gesture, &str> = BTreeMap::new();
        for (name, b) in &self.gestures {
            let key = format!("gestures.{name}");
            let g = Gesture::parse_name(name).ok_or_else(|| {
                invalid(
                    &key,
                    format!("is not a gesture; known names: {}", Gesture::known_names()),
                )
            })?;
            // Two spellings of one gesture would leave which mapping wins to the key order.
            if let Some(first) = spelled.insert(g, name) {
                return Err(invalid(
                    &key,
                    format!("and `gestures.{first}` both name {g}; keep one of them"),
                ));
            }
            if g == Gesture::Stop || g == Gesture::None {
                return Err(invalid(&key, format!("cannot be mapped ({g} is reserved)")));
            }
            if *b != Behaviour::Ignore && (g == e.confirm_gesture || g == self.stop.resume_gesture) {
                return Err(invalid(
                    &key,
                    format!("{g} confirms / resumes, so it must map to \"ignore\""),
                ));
            }
        }
        for g in [e.confirm_gesture, self.stop.resume_gesture] {
            if g != Gesture::None && self.behaviour(g) != Behaviour::Ignore {
                return Err(invalid(
                    &format!("gestures.{g}"),
                    "a confirming gesture must map to \"ignore\"",
                ));
            }
        }
        Ok(())
    }
}

fn range(key: &str, v: f64, lo: f64, hi: f64) -> Result<(), ConfigError> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(invalid(key, format!("is {v}, expected a number in [{lo}, {hi}]")))
    }
}

fn count(key: &str, v: u32) -> Result<(), ConfigError> {
    if (1..=1000).contains(&v) {
        Ok(())
    } else {
        Err(invalid(key, format!("is {v}, expected 1..=1000")))
    }
}
