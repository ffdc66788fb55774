//! Range checks and per-class resolution of a [`Config`].

use crate::gesture::{Gesture, Kind};

use super::{ClassPolicy, Config, ConfigError};

/// A validated config's per-class tables, indexed by `Gesture::index()`.
#[derive(Debug, Clone, PartialEq)]
pub struct Resolved {
    pub policy: [ClassPolicy; Gesture::COUNT],
    pub kinds: [Kind; Gesture::COUNT],
    /// `gate.held_dynamic` as a mask over `Gesture::ALL`.
    pub held_dynamic: [bool; Gesture::COUNT],
}

fn check<T: PartialOrd + std::fmt::Display + Copy>(key: &str, v: T, lo: T, hi: T) -> Result<(), ConfigError> {
    // `!(..)` so that NaN fails too.
    if !(v >= lo && v <= hi) {
        return Err(ConfigError::invalid(
            key,
            format!("is {v}, expected a value in {lo}..={hi}"),
        ));
    }
    Ok(())
}

fn class_key(section: &str, name: &str) -> Result<Gesture, ConfigError> {
    let key = format!("{section}.{name}");
    let g = Gesture::parse_name(name).ok_or_else(|| {
        ConfigError::invalid(
            &key,
            format!("is not a gesture; known names: {}", Gesture::known_names()),
        )
    })?;
    if g == Gesture::None {
        return Err(ConfigError::invalid(
            key,
            "NONE is the no-gesture outcome; it has no kind or thresholds",
        ));
    }
    Ok(g)
}

fn check_policy(key: &str, p: &ClassPolicy) -> Result<(), ConfigError> {
    let k = |f: &str| format!("{key}.{f}");
    // Written so that NaN fails too.
    if p.enter.is_nan() || p.enter <= 0.0 {
        return Err(ConfigError::invalid(
            k("enter"),
            format!("is {}, expected a probability above 0", p.enter),
        ));
    }
    if p.enter >= 1.0 {
        return Err(ConfigError::invalid(
            k("enter"),
            format!("is {}: can never fire, fused probabilities stay below 1", p.enter),
        ));
    }
    if !(p.exit >= 0.0 && p.exit < p.enter) {
        return Err(ConfigError::invalid(
            k("exit"),
            format!(
                "is {}, expected 0 <= exit < enter ({}) for hysteresis",
                p.exit, p.enter
            ),
        ));
    }
    if p.margin.is_nan() || p.margin < 0.0 {
        return Err(ConfigError::invalid(
            k("margin"),
            format!("is {}, expected a value >= 0", p.margin),
        ));
    }
    if p.margin >= 1.0 {
        return Err(ConfigError::invalid(
            k("margin"),
            format!(
                "is {}: can never fire, the lead over the runner-up stays below 1",
                p.margin
            ),
        ));
    }
    check(&k("hold"), p.hold, 1, 1000)?;
    check(&k("refractory_s"), p.refractory_s, 0.0, 3600.0)?;
    Ok(())
}

pub(super) fn resolve(c: &Config) -> Result<Resolved, ConfigError> {
    let w = &c.window;
    check("window.len", w.len, 2, 1000)?;
    check("window.stride", w.stride, 1, w.len)?;
    check("window.min_frames", w.min_frames, 1, w.len)?;

    check("stream.stall_after_s", c.stream.stall_after_s, 0.01, 60.0)?;
    check(
        "stream.reset_after_gap_s",
        c.stream.reset_after_gap_s,
        0.01,
        600.0,
    )?;

    for (key, t) in [
        ("calibration.sttr_temperature", c.calibration.sttr_temperature),
        ("calibration.mlp_temperature", c.calibration.mlp_temperature),
    ] {
        if let Some(t) = t {
            check(key, t, 0.05, 100.0)?;
        }
    }

    let f = &c.fusion;
    check("fusion.sttr_weight_static", f.sttr_weight_static, 0.0, 1.0)?;
    check("fusion.sttr_weight_dynamic", f.sttr_weight_dynamic, 0.0, 1.0)?;
    check("fusion.confidence_power", f.confidence_power, 0.0, 8.0)?;
    check("fusion.coverage_power", f.coverage_power, 0.0, 8.0)?;
    check("fusion.mlp_span", f.mlp_span, 1, 300)?;
    check("fusion.mlp_min_usable", f.mlp_min_usable, 1, f.mlp_span)?;

    let g = &c.gate;
    for (key, v) in [
        ("gate.sttr_min_fill", g.sttr_min_fill),
        ("gate.sttr_min_real", g.sttr_min_real),
    ] {
        if !(v > 0.0 && v <= 1.0) {
            return Err(ConfigError::invalid(
                key,
                format!("is {v}, expected a share of the window in (0, 1]"),
            ));
        }
    }
    check("gate.dynamic_min_motion", g.dynamic_min_motion, 0.0, 10.0)?;
    check("gate.static_sttr_veto", g.static_sttr_veto, 0.5, 1.0)?;
    check("gate.static_min_mlp", g.static_min_mlp, 0.0, 0.99)?;
    if !(g.max_turn == 0.0 || (1.0..=100.0).contains(&g.max_turn)) {
        return Err(ConfigError::invalid(
            "gate.max_turn",
            format!("is {}, expected 0 (off) or a ratio in 1..=100", g.max_turn),
        ));
    }
    check("gate.static_max_hold_motion", g.static_max_hold_motion, 0.0, 10.0)?;
    check("gate.stop_max_hold_motion", g.stop_max_hold_motion, 0.0, 10.0)?;
    check("gate.me_tip_max_above", g.me_tip_max_above, 0.0, 10.0)?;
    check("gate.me_tip_max_below", g.me_tip_max_below, 0.0, 10.0)?;
    check("gate.me_min_index_reach", g.me_min_index_reach, 0.0, 10.0)?;
    check("gate.stop_tip_max_below", g.stop_tip_max_below, 0.0, 10.0)?;

    check_policy("policy.default", &c.policy.default)?;
    let mut policy = [c.policy.default; Gesture::COUNT];
    let mut seen = [None::<&str>; Gesture::COUNT];
    for (name, patch) in &c.policy.class {
        let g = class_key("policy.class", name)?;
        if let Some(prev) = seen[g.index()].replace(name) {
            return Err(ConfigError::invalid(
                format!("policy.class.{name}"),
                format!("names the same class as `policy.class.{prev}` ({g})"),
            ));
        }
        policy[g.index()] = patch.apply(c.policy.default);
        check_policy(&format!("policy.class.{name}"), &policy[g.index()])?;
    }

    let mut kinds = Gesture::ALL.map(Gesture::default_kind);
    let mut seen = [None::<&str>; Gesture::COUNT];
    for (name, kind) in &c.kinds {
        let g = class_key("kinds", name)?;
        if let Some(prev) = seen[g.index()].replace(name) {
            return Err(ConfigError::invalid(
                format!("kinds.{name}"),
                format!("names the same class as `kinds.{prev}` ({g})"),
            ));
        }
        kinds[g.index()] = *kind;
    }
    let mut held_dynamic = [false; Gesture::COUNT];
    for name in &c.gate.held_dynamic {
        // A static gesture named here is moot, not wrong: it has no moving-arm rule to pass, and a
        // `[kinds]` table that makes BUDDY_UP static must not fail on the built-in list.
        let g = class_key("gate.held_dynamic", name)?;
        held_dynamic[g.index()] = true;
    }
    Ok(Resolved {
        policy,
        kinds,
        held_dynamic,
    })
}
