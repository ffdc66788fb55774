//! Whether an engine config and a mission config agree on STOP, so that every STOP the engine fires is a
//! STOP the mission acts on. `diverlink run` refuses to start on a pair that does not, and `diverlink
//! tune` only writes configs that agree (docs/config.md, "Engine and mission agree on STOP").
//!
//! The engine fires STOP on a step where STOP's fused probability is at least its `enter` and reports
//! that probability as the decision's confidence; the steps before it are not STOP decisions (a run still
//! building up its hold decides `None` or the gesture still active). The mission acts on a STOP decision
//! whose confidence is at least `stop.min_confidence` once `stop.persistence` of them came in a row. So
//! the fired step is accepted for certain exactly when `enter >= stop.min_confidence` and
//! `stop.persistence == 1`; any later step of a held STOP may already sit between `exit` and
//! `stop.min_confidence`, so a longer mission persistence could drop a STOP the engine fired.
//!
//! Every other gesture needs no check: the run loop hands the mission the engine's `fired` verdict
//! (`fsm::Event::Decision::fired`), and the mission acts on such a gesture exactly on the engine's fire,
//! ignoring its own `decisions.min_confidence` and `decisions.persistence` (those only count decisions
//! from a source without a policy, a replayed decision file). So the engine's `enter`, `margin`, `hold`
//! and `refractory_s` alone decide when a gesture counts, and no second threshold has to agree with them.

use std::cmp::Ordering;

use crate::fsm::MissionConfig;
use crate::gesture::Gesture;

use super::{Config, ConfigError};

/// Why an engine config and a mission config cannot run together. Messages name the field on each side.
#[derive(Debug, thiserror::Error)]
pub enum ChainError {
    #[error(transparent)]
    Engine(#[from] ConfigError),
    #[error(
        "engine `{enter_key}` = {enter} is below mission `stop.min_confidence` = {min_confidence}: a STOP \
         the engine fires would be dropped by the mission; raise `policy.class.STOP.enter` to at least \
         {min_confidence} or lower `stop.min_confidence` to at most {enter}"
    )]
    StopThreshold {
        /// Where the engine's STOP enter comes from: `policy.class.<name>.enter` or `policy.default.enter`.
        enter_key: String,
        enter: f32,
        min_confidence: f32,
    },
    #[error(
        "mission `stop.persistence` = {persistence} asks for {persistence} STOP decisions in a row at \
         `stop.min_confidence`, but the engine's STOP is sure to reach that level only on the step it \
         fires (engine `{hold_key}` = {hold} is the engine's persistence): a STOP the engine fires would \
         be dropped by the mission; set `stop.persistence` = 1 and raise `{hold_key}` instead"
    )]
    StopPersistence {
        persistence: u32,
        hold_key: String,
        hold: u32,
    },
}

/// Check that every STOP `engine` fires is accepted by `mission` (module docs); the first disagreement
/// found, naming both fields. An invalid engine config is reported as such.
pub fn check_chain(engine: &Config, mission: &MissionConfig) -> Result<(), ChainError> {
    let stop = engine.resolve()?.policy[Gesture::Stop.index()];
    // A NaN on either side disagrees too.
    if (stop.enter.partial_cmp(&mission.stop.min_confidence)).is_none_or(Ordering::is_lt) {
        return Err(ChainError::StopThreshold {
            enter_key: stop_key(engine, "enter", |p| p.enter.is_some()),
            enter: stop.enter,
            min_confidence: mission.stop.min_confidence,
        });
    }
    if mission.stop.persistence != 1 {
        return Err(ChainError::StopPersistence {
            persistence: mission.stop.persistence,
            hold_key: stop_key(engine, "hold", |p| p.hold.is_some()),
            hold: stop.hold,
        });
    }
    Ok(())
}

/// The dotted key STOP's `field` comes from: its own `policy.class` entry (under whatever alias the file
/// uses) when that sets it, else `policy.default`.
fn stop_key(engine: &Config, field: &str, sets: impl Fn(&super::ClassPolicyPatch) -> bool) -> String {
    engine
        .policy
        .class
        .iter()
        .find(|(name, patch)| Gesture::parse_name(name) == Some(Gesture::Stop) && sets(patch))
        .map(|(name, _)| format!("policy.class.{name}.{field}"))
        .unwrap_or_else(|| format!("policy.default.{field}"))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    fn engine(toml: &str) -> Config {
        Config::from_toml_str(toml).unwrap()
    }

    #[test]
    fn the_defaults_and_the_shipped_config_agree_with_the_default_mission() {
        let mission = MissionConfig::default();
        check_chain(&Config::default(), &mission).unwrap();
        let shipped = Config::for_bundle_dir(&crate::default_bundle_dir()).unwrap();
        check_chain(&shipped, &mission).unwrap();
        // Equal thresholds agree: the fired step's confidence is at least enter, hence at least the
        // mission's minimum.
        let mut m = MissionConfig::default();
        m.stop.min_confidence = Config::default().resolve().unwrap().policy[Gesture::Stop.index()].enter;
        check_chain(&Config::default(), &m).unwrap();
    }

    #[test]
    fn an_engine_stop_below_the_mission_threshold_names_both_fields() {
        let e = check_chain(
            &engine("[policy.class.STOP]\nenter = 0.3\nexit = 0.2\n"),
            &MissionConfig::default(),
        )
        .unwrap_err();
        let msg = e.to_string();
        assert!(matches!(e, ChainError::StopThreshold { .. }), "{e:?}");
        assert!(
            msg.contains("`policy.class.STOP.enter` = 0.3") && msg.contains("`stop.min_confidence` = 0.5"),
            "{msg}"
        );
        // The alias the file uses is the key named; without an override the default's key is.
        let msg = check_chain(
            &engine("[policy.class.stop]\nenter = 0.45\nexit = 0.3\n"),
            &MissionConfig::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(msg.contains("`policy.class.stop.enter` = 0.45"), "{msg}");
        let mut cfg = engine(
            "[policy.default]\nenter = 0.45\nexit = 0.3\nmargin = 0.1\nhold = 3\nrefractory_s = 2.0\n",
        );
        cfg.policy.class.clear();
        let msg = check_chain(&cfg, &MissionConfig::default())
            .unwrap_err()
            .to_string();
        assert!(msg.contains("`policy.default.enter` = 0.45"), "{msg}");
    }

    #[test]
    fn a_mission_threshold_above_the_engine_stop_is_refused_too() {
        // The other direction: the engine unchanged, the mission raised past it.
        let mut m = MissionConfig::default();
        m.stop.min_confidence = 0.55;
        let msg = check_chain(&Config::default(), &m).unwrap_err().to_string();
        assert!(
            msg.contains("`policy.class.STOP.enter` = 0.5") && msg.contains("`stop.min_confidence` = 0.55"),
            "{msg}"
        );
        m.stop.min_confidence = f32::NAN;
        assert!(check_chain(&Config::default(), &m).is_err());
    }

    #[test]
    fn mission_stop_persistence_above_one_is_refused_naming_the_engine_hold() {
        let mut m = MissionConfig::default();
        m.stop.persistence = 3;
        let e = check_chain(&Config::default(), &m).unwrap_err();
        assert!(
            matches!(
                e,
                ChainError::StopPersistence {
                    persistence: 3,
                    hold: 6,
                    ..
                }
            ),
            "{e:?}"
        );
        let msg = e.to_string();
        assert!(
            msg.contains("`stop.persistence` = 3") && msg.contains("`policy.class.STOP.hold` = 6"),
            "{msg}"
        );
    }

    /// The chain end to end for the gestures other than STOP: `engine`'s decision policy on an ASCEND
    /// showing that fires just above ASCEND's `enter`, dips between its `exit` and `enter` and rises
    /// again, fed to an engaged default mission as the run loop feeds it; the number of policy fires and
    /// of ASCENDs the mission executes.
    pub(crate) fn fires_and_commands(engine: &Config) -> (usize, usize) {
        use crate::arbiter::Policy;
        use crate::fsm::{DiverBox, Event, Mission, Operator, VehicleStatus};

        let resolved = engine.resolve().unwrap();
        let ascend = resolved.policy[Gesture::Ascend.index()];
        let (enter, dip) = (ascend.enter, (ascend.exit + ascend.enter) / 2.0);
        let mut policy = Policy::new(&resolved);
        let mut cfg = MissionConfig::default();
        cfg.engaged.confirm.clear();
        cfg.motion.vertical_s = 0.2;
        let mut m = Mission::new(cfg).unwrap();
        let peaked = |g: Gesture, p: f32| {
            let mut v = [(1.0 - p) / (Gesture::COUNT - 1) as f32; Gesture::COUNT];
            v[g.index()] = p;
            v
        };
        let diver = |size: f64| DiverBox {
            cx: 0.5,
            cy: 0.5,
            w: size,
            h: size,
            scale: Some(size),
        };
        let link = VehicleStatus {
            armed: true,
            mode: Some(2),
            link_alive: true,
            overridden: false,
        };
        // Start, approach from afar, engage near; then the ASCEND showing.
        m.handle(&Event::Operator(Operator::Start));
        let mut periods: Vec<([f32; Gesture::COUNT], DiverBox)> = Vec::new();
        periods.extend([(peaked(Gesture::None, 0.95), diver(0.1)); 15]);
        periods.extend([(peaked(Gesture::None, 0.95), diver(0.3)); 10]);
        let showing = 25..145;
        periods.extend([(peaked(Gesture::Ascend, enter + 0.02), diver(0.3)); 30]);
        periods.extend([(peaked(Gesture::Ascend, dip), diver(0.3)); 30]);
        periods.extend([(peaked(Gesture::Ascend, 0.95), diver(0.3)); 30]);
        periods.extend([(peaked(Gesture::None, 0.95), diver(0.3)); 30]);
        let (mut fires, mut commands, mut state) = (0, 0, m.state_name());
        for (i, (p, b)) in periods.iter().enumerate() {
            let t = i as f64 / 30.0;
            let step = policy.step(p, t);
            fires += usize::from(step.fired && step.gesture == Gesture::Ascend);
            m.handle(&Event::Vehicle(link));
            m.handle(&Event::Decision {
                gesture: step.gesture,
                confidence: step.confidence,
                fired: Some(step.fired),
            });
            m.handle(&Event::Diver(Some(*b)));
            m.handle(&Event::Tick { now: t });
            if i == showing.start {
                assert_eq!(m.state_name(), "Engaged.Awaiting", "enter {enter}");
            }
            let now = m.state_name();
            commands += usize::from(now == "Engaged.Executing" && state != now);
            state = now;
        }
        (fires, commands)
    }

    #[test]
    fn every_gesture_the_engine_fires_is_one_mission_command_whatever_its_enter() {
        // tune's whole `enter` grid, below and above the mission's decisions.min_confidence (0.6): the
        // mission neither drops a fire below it nor counts a dip and re-rise across it as a second one.
        assert!((MissionConfig::default().decisions.min_confidence - 0.6).abs() < 1e-6);
        for enter in [0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9] {
            // ASCEND's own entry, so that STOP keeps its defaults (its exit under its enter).
            let mut engine = Config::default();
            let ascend = engine.policy.class.entry("ASCEND".into()).or_default();
            ascend.enter = Some(enter);
            ascend.exit = Some(enter * 0.6);
            check_chain(&engine, &MissionConfig::default()).unwrap();
            assert_eq!(fires_and_commands(&engine), (1, 1), "enter {enter}");
        }
    }

    #[test]
    fn an_invalid_engine_config_is_reported_as_such() {
        let mut cfg = Config::default();
        cfg.window.stride = 0;
        let e = check_chain(&cfg, &MissionConfig::default()).unwrap_err();
        assert!(
            matches!(&e, ChainError::Engine(c) if c.key() == Some("window.stride")),
            "{e:?}"
        );
    }
}
