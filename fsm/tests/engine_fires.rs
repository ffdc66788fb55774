//! Decisions that carry their engine's `fired` verdict: one engine fire is one mission command, whatever
//! the confidence does while the gesture stays active; STOP stays level-triggered.

mod common;

use common::{LINK_UP, Rig, near};
use diverlink_fsm::{Event, Gesture, MissionConfig};

/// Engaged, with no confirmation and short motions, so that each accepted ASCEND runs and ends on its own.
fn rig() -> Rig {
    let mut cfg = MissionConfig::default();
    cfg.engaged.confirm.clear();
    cfg.motion.vertical_s = 0.2;
    Rig::engaged(cfg)
}

/// One control period with this decision and the diver near; then enough quiet periods (the same decision
/// repeated as not fired, as the engine reports an active gesture) for a motion to end.
fn decide(r: &mut Rig, g: Gesture, confidence: f32, fired: Option<bool>, periods: usize) {
    for i in 0..periods {
        r.send(Event::Vehicle(LINK_UP));
        r.send(Event::Decision {
            gesture: g,
            confidence,
            fired: if i == 0 { fired } else { fired.map(|_| false) },
        });
        r.send(Event::Diver(Some(near())));
        r.tick();
    }
}

/// How many times the mission started executing a behaviour.
fn executions(r: &Rig) -> usize {
    r.trace
        .windows(2)
        .filter(|w| w[0].1 != "Engaged.Executing" && w[1].1 == "Engaged.Executing")
        .count()
}

#[test]
fn a_dip_and_re_rise_within_one_engine_activation_is_one_command() {
    // The engine fires ASCEND at 0.9, keeps it active through a dip to 0.5 (above its exit, below the
    // mission's decisions.min_confidence) and a re-rise to 0.8: one fire, so one ASCEND.
    let mut r = rig();
    decide(&mut r, Gesture::Ascend, 0.9, Some(true), 10);
    decide(&mut r, Gesture::Ascend, 0.5, Some(false), 10);
    decide(&mut r, Gesture::Ascend, 0.8, Some(false), 10);
    assert_eq!(executions(&r), 1, "{:?}", r.trace);
    assert_eq!(r.m.state_name(), "Engaged.Awaiting");
}

#[test]
fn a_new_fire_after_none_is_a_second_command() {
    let mut r = rig();
    decide(&mut r, Gesture::Ascend, 0.9, Some(true), 10);
    decide(&mut r, Gesture::None, 0.9, Some(false), 10);
    decide(&mut r, Gesture::Ascend, 0.8, Some(true), 10);
    assert_eq!(executions(&r), 2, "{:?}", r.trace);
}

#[test]
fn an_engine_fire_counts_below_the_missions_own_threshold() {
    // The engine's policy is the one that decides when a gesture counts: a fire at 0.45 is a command,
    // though the mission's gate alone (decisions.min_confidence 0.6) would drop it.
    let mut r = rig();
    assert!(r.m.config().decisions.min_confidence > 0.45);
    decide(&mut r, Gesture::Ascend, 0.45, Some(true), 10);
    assert_eq!(executions(&r), 1, "{:?}", r.trace);
    // Without a verdict the mission's gate decides, as before.
    let mut r = rig();
    decide(&mut r, Gesture::Ascend, 0.45, None, 10);
    assert_eq!(executions(&r), 0, "{:?}", r.trace);
}

#[test]
fn without_a_verdict_the_missions_gate_still_counts_a_re_rise() {
    // A decision file has no policy: the mission's own gate resets on the low-confidence decision.
    let mut r = rig();
    decide(&mut r, Gesture::Ascend, 0.9, None, 10);
    decide(&mut r, Gesture::Ascend, 0.5, None, 10);
    decide(&mut r, Gesture::Ascend, 0.8, None, 10);
    assert_eq!(executions(&r), 2, "{:?}", r.trace);
}

#[test]
fn a_stop_the_engine_only_reports_active_still_stops() {
    // STOP is level-triggered on both sides: a STOP decision counts whether or not it is the fire.
    let mut r = rig();
    decide(&mut r, Gesture::Stop, 0.9, Some(false), 1);
    assert_eq!(r.m.state_name(), "Stopped");
}
