//! One test per safety rule of the mission (docs/mission.md, "Safety rules").

mod common;

use common::*;
use diverlink_fsm::command::axis;
use diverlink_fsm::{Behaviour, Command, Event, Gesture, LogEntry, MissionConfig, Operator, VehicleStatus};

/// A rig in each state the machine can be in while active (plus Idle), with the motion it was making.
fn every_state() -> Vec<(&'static str, Rig)> {
    let cfg = MissionConfig::default;
    let mut out = vec![("Idle", Rig::new(cfg()))];
    let mut r = Rig::started(cfg());
    r.hold_for(0.2, Gesture::None, None);
    out.push(("Search", r));
    let mut r = Rig::started(cfg());
    r.hold_for(0.5, Gesture::None, Some(far()));
    out.push(("Approach", r));
    out.push(("Engaged.Awaiting", Rig::engaged(cfg())));
    let mut r = Rig::engaged(cfg());
    r.gesture(Gesture::Ascend, Some(near()));
    out.push(("Engaged.Confirming", r));
    for g in [
        Gesture::Ascend,
        Gesture::Descend,
        Gesture::Left,
        Gesture::Right,
        Gesture::Me,
        Gesture::Level,
    ] {
        let mut r = Rig::engaged(cfg());
        r.command(g);
        r.step(Gesture::None, Some(if g == Gesture::Me { far() } else { near() }));
        out.push(("Engaged.Executing", r));
    }
    let mut r = Rig::following(cfg());
    r.hold_for(0.5, Gesture::None, Some(far()));
    out.push(("Following", r));
    let mut r = Rig::following(cfg());
    r.hold_for(2.5, Gesture::None, None);
    out.push(("LostHold", r));
    out
}

#[test]
fn the_fixtures_reach_every_state_and_move_where_expected() {
    for (name, r) in every_state() {
        assert_eq!(r.m.state_name(), name);
        if matches!(name, "Search" | "Approach" | "Following") {
            assert!(
                r.m.command().is_motion(),
                "{name} should be moving: {:?}",
                r.m.command()
            );
        }
    }
}

#[test]
fn stop_wins_in_every_state_at_once() {
    for (name, mut r) in every_state() {
        // The STOP decision alone, no tick: the command must already be motionless.
        let c = r.send(Event::Decision {
            gesture: Gesture::Stop,
            confidence: 0.9,
            fired: None,
        });
        assert!(!c.is_motion(), "{name}: {c:?} right after STOP");
        let c = r.tick();
        assert!(!c.is_motion(), "{name}: {c:?} one tick after STOP");
        let expected = if name == "Idle" { "Idle" } else { "Stopped" };
        assert_eq!(r.m.state_name(), expected, "from {name}");
        // And it stays stopped whatever the diver does, short of the resume gesture.
        for g in [Gesture::FollowMe, Gesture::Ascend, Gesture::Me] {
            let c = r.hold_for(1.0, g, Some(far()));
            assert!(!c.is_motion(), "{name}: {c:?} after {g}");
        }
    }
}

#[test]
fn abort_wins_in_every_state_at_once() {
    for (name, mut r) in every_state() {
        let c = r.send(Event::Operator(Operator::Abort));
        assert!(!c.is_motion(), "{name}: {c:?}");
        assert_eq!(r.m.state_name(), "Stopped", "from {name}");
        // A diver's resume gesture does not lift an operator abort.
        r.gesture(Gesture::Okay, Some(near()));
        assert_eq!(r.m.state_name(), "Stopped");
        r.send(Event::Operator(Operator::Start));
        r.step(Gesture::None, None);
        assert_eq!(r.m.state_name(), "Search", "Start leaves an abort");
    }
}

#[test]
fn no_motion_while_stopped_or_in_failsafe() {
    let mut r = Rig::following(MissionConfig::default());
    r.gesture(Gesture::Stop, Some(far()));
    assert_eq!(r.m.state_name(), "Stopped");
    assert_eq!(r.m.command(), Command::Hold);
    for _ in 0..100 {
        assert!(!r.step(Gesture::FollowMe, Some(far())).is_motion());
    }
    let mut r = Rig::following(MissionConfig::default());
    r.send(Event::Vehicle(VehicleStatus {
        link_alive: false,
        ..LINK_UP
    }));
    assert_eq!(r.m.state_name(), "Failsafe");
    assert_eq!(r.m.command(), Command::Neutral);
    // The link comes back, the diver keeps gesturing: Failsafe is latched.
    for g in [Gesture::FollowMe, Gesture::Okay, Gesture::Me, Gesture::Okay] {
        r.gesture(g, Some(far()));
        assert_eq!(r.m.command(), Command::Neutral);
    }
    assert_eq!(r.m.state_name(), "Failsafe");
}

#[test]
fn a_vehicle_taken_over_by_its_pilot_means_failsafe_in_every_active_state() {
    for (name, mut r) in every_state() {
        let c = r.send(Event::Vehicle(VehicleStatus {
            overridden: true,
            mode: Some(19),
            ..LINK_UP
        }));
        assert!(!c.is_motion(), "{name}: {c:?} right after the override");
        let expected = if name == "Idle" { "Idle" } else { "Failsafe" };
        assert_eq!(r.m.state_name(), expected, "from {name}");
        if name != "Idle" {
            let why = r.m.drain_log().into_iter().rev().find_map(|e| match e {
                LogEntry::Transition {
                    to: "Failsafe",
                    reason,
                    ..
                } => Some(reason),
                _ => None,
            });
            assert!(
                why.as_deref()
                    .is_some_and(|w| w.contains("left the commanded mode")),
                "{name}: {why:?}"
            );
        }
        // The override stays reported (the link latches it): an operator Start cannot restart the mission.
        r.send(Event::Operator(Operator::Start));
        for _ in 0..40 {
            r.send(Event::Vehicle(VehicleStatus {
                overridden: true,
                ..LINK_UP
            }));
            r.send(Event::Decision {
                gesture: Gesture::None,
                confidence: 0.9,
                fired: None,
            });
            r.send(Event::Diver(Some(far())));
            assert!(!r.tick().is_motion(), "{name}: motion while overridden");
        }
        assert!(
            matches!(r.m.state_name(), "Idle" | "Failsafe"),
            "{name}: {}",
            r.m.state_name()
        );
    }
}

#[test]
fn diver_stop_can_be_lifted_by_the_resume_gesture_only_into_holding() {
    let mut r = Rig::following(MissionConfig::default());
    r.gesture(Gesture::Stop, Some(near()));
    r.gesture(Gesture::Okay, Some(near()));
    assert_eq!(r.m.state_name(), "Engaged.Awaiting");
    assert_eq!(r.m.command(), Command::Hold);
}

#[test]
fn a_silent_or_stalled_decision_stream_means_neutral_then_failsafe() {
    let cfg = MissionConfig::default();
    let timeout = cfg.inputs.decision_timeout_s;
    let mut r = Rig::following(cfg.clone());
    // Diver and vehicle still report, but the decisions stop.
    let mut t_quiet = 0.0;
    while r.m.state_name() == "Following" {
        r.send(Event::Vehicle(LINK_UP));
        r.send(Event::Diver(Some(far())));
        r.tick();
        t_quiet += DT;
        assert!(
            t_quiet <= timeout + 2.0 * DT,
            "still following after {t_quiet} s without decisions"
        );
    }
    assert_eq!(r.m.state_name(), "Failsafe");
    assert_eq!(r.m.command(), Command::Neutral);

    // An explicit stall is immediate.
    let mut r = Rig::following(cfg);
    r.hold_for(0.5, Gesture::None, Some(far()));
    assert!(r.m.command().is_motion());
    let c = r.send(Event::NoDecision);
    assert_eq!(c, Command::Neutral);
    assert_eq!(r.m.state_name(), "Failsafe");
}

#[test]
fn missing_vehicle_status_means_neutral_then_failsafe() {
    let cfg = MissionConfig::default();
    let timeout = cfg.inputs.vehicle_timeout_s;
    let mut r = Rig::following(cfg);
    let mut quiet = 0.0;
    while r.m.state_name() == "Following" {
        r.send(Event::Decision {
            gesture: Gesture::None,
            confidence: 0.9,
            fired: None,
        });
        r.send(Event::Diver(Some(far())));
        r.tick();
        quiet += DT;
        assert!(quiet <= timeout + 2.0 * DT);
    }
    assert_eq!(r.m.state_name(), "Failsafe");
    assert_eq!(r.m.command(), Command::Neutral);
}

#[test]
fn start_waits_for_live_inputs() {
    let mut r = Rig::new(MissionConfig::default());
    r.send(Event::Operator(Operator::Start));
    for _ in 0..20 {
        r.tick();
        assert_eq!(r.m.state_name(), "Idle");
        assert_eq!(r.m.command(), Command::Neutral);
    }
    r.step(Gesture::None, None);
    assert_eq!(r.m.state_name(), "Search");
}

#[test]
fn a_stalled_mission_loop_reads_as_neutral() {
    let mut r = Rig::following(MissionConfig::default());
    r.hold_for(0.5, Gesture::None, Some(far()));
    let tick_timeout = r.m.config().inputs.tick_timeout_s;
    assert!(r.m.command_at(r.t).is_motion());
    assert_eq!(r.m.command_at(r.t + tick_timeout + 0.01), Command::Neutral);
}

#[test]
fn lost_diver_means_hold_then_search() {
    let cfg = MissionConfig::default();
    let (give_up, hold) = (cfg.follow.give_up_s, cfg.lost.hold_s);
    let mut r = Rig::following(cfg);
    r.hold_for(1.0, Gesture::None, Some(far()));
    let lost_at = r.t;
    // Briefly lost: still Following, but never surging or heaving blind. (Inputs are stamped with the
    // previous tick's time, hence the margin of two periods.)
    while r.t < lost_at + give_up - 2.0 * DT {
        let c = r.step(Gesture::None, None);
        assert_eq!(r.m.state_name(), "Following");
        assert_eq!(surge(&c), 0.0);
        assert_eq!(c.wrench()[axis::HEAVE], 0.0);
    }
    r.hold_for(2.0 * DT, Gesture::None, None);
    assert_eq!(r.m.state_name(), "LostHold");
    assert_eq!(r.m.command(), Command::Hold);
    let held_at = r.t;
    while r.m.state_name() == "LostHold" {
        let c = r.step(Gesture::None, None);
        if r.m.state_name() == "LostHold" {
            assert_eq!(c, Command::Hold);
        }
        assert!(r.t < held_at + hold + 2.0 * DT);
    }
    assert_eq!(r.m.state_name(), "Search");
    assert!(r.hold_for(0.5, Gesture::None, None).wrench()[axis::YAW] != 0.0);
}

#[test]
fn an_old_diver_box_counts_as_lost() {
    let cfg = MissionConfig::default();
    let give_up = cfg.follow.give_up_s;
    let mut r = Rig::following(cfg);
    // The detector stops reporting at all (no `Diver` events): the last box goes stale.
    for _ in 0..((give_up + 0.5) / DT) as usize {
        r.send(Event::Vehicle(LINK_UP));
        r.send(Event::Decision {
            gesture: Gesture::None,
            confidence: 0.9,
            fired: None,
        });
        r.tick();
    }
    assert_eq!(r.m.state_name(), "LostHold");
}

#[test]
fn no_behaviour_without_confirmation() {
    let mut r = Rig::engaged(MissionConfig::default());
    r.gesture(Gesture::Ascend, Some(near()));
    assert_eq!(r.m.state_name(), "Engaged.Confirming");
    // No OKAY: nothing moves, and the request expires.
    let timeout = r.m.config().engaged.confirm_timeout_s;
    let c = r.hold_for(timeout + 0.2, Gesture::None, Some(near()));
    assert!(!c.is_motion());
    assert!(r.trace.iter().rev().take(50).all(|(_, _, c)| !c.is_motion()));
    assert_eq!(r.m.state_name(), "Engaged.Awaiting");
    // Another gesture instead of OKAY cancels.
    r.gesture(Gesture::Ascend, Some(near()));
    r.gesture(Gesture::Left, Some(near()));
    assert_eq!(r.m.state_name(), "Engaged.Awaiting");
    // With OKAY it runs: up for the configured time, then back to awaiting.
    r.command(Gesture::Ascend);
    assert_eq!(r.m.behaviour(), Some(Behaviour::Ascend));
    let c = r.hold_for(1.0, Gesture::None, Some(near()));
    assert!(c.wrench()[axis::HEAVE] > 0.0, "{c:?}");
    r.hold_for(r.m.config().motion.vertical_s, Gesture::None, Some(near()));
    assert_eq!(r.m.state_name(), "Engaged.Awaiting");
}

#[test]
fn no_behaviour_without_the_required_persistence() {
    let mut cfg = MissionConfig::default();
    cfg.decisions.persistence = 4;
    cfg.engaged.confirm.clear();
    let mut r = Rig::engaged(cfg);
    // Three ASCEND decisions, a low-confidence one, three more: never four in a row.
    for _ in 0..3 {
        r.step(Gesture::Ascend, Some(near()));
    }
    r.send(Event::Decision {
        gesture: Gesture::Ascend,
        confidence: 0.3,
        fired: None,
    });
    for _ in 0..3 {
        r.step(Gesture::Ascend, Some(near()));
    }
    r.step(Gesture::None, Some(near()));
    assert_eq!(r.m.state_name(), "Engaged.Awaiting");
    assert!(!r.m.command().is_motion());
    for _ in 0..4 {
        r.step(Gesture::Ascend, Some(near()));
    }
    assert_eq!(r.m.state_name(), "Engaged.Executing");
}

#[test]
fn a_held_gesture_fires_once() {
    let mut cfg = MissionConfig::default();
    cfg.engaged.confirm.clear();
    cfg.motion.lateral_s = 0.5;
    let mut r = Rig::engaged(cfg);
    r.hold_for(3.0, Gesture::Left, Some(near()));
    let runs = r
        .trace
        .windows(2)
        .filter(|w| w[0].1 != "Engaged.Executing" && w[1].1 == "Engaged.Executing");
    assert_eq!(runs.count(), 1);
    assert_eq!(r.m.state_name(), "Engaged.Awaiting");
}

#[test]
fn the_speed_cap_holds_for_every_command() {
    let mut cfg = MissionConfig::default();
    cfg.limits.speed_cap = 0.2;
    cfg.motion.vertical_speed = 1.0;
    cfg.follow.kp_surge = 50.0;
    cfg.follow.max_backoff = 1.0;
    let mut r = Rig::following(cfg);
    r.hold_for(
        3.0,
        Gesture::None,
        Some(diverlink_fsm::DiverBox {
            cx: 0.0,
            cy: 1.0,
            w: 0.01,
            h: 0.01,
            scale: Some(0.01),
        }),
    );
    r.gesture(Gesture::Level, Some(near()));
    r.command(Gesture::Ascend);
    r.hold_for(3.0, Gesture::None, Some(near()));
    assert!(r.trace.iter().any(|(_, _, c)| c.is_motion()));
    for (t, s, c) in &r.trace {
        assert!(c.wrench().amax() <= 0.2 + 1e-12, "{t} {s} {c:?}");
    }
}

#[test]
fn the_log_records_transitions_with_reasons() {
    let mut r = Rig::following(MissionConfig::default());
    let log = r.m.drain_log();
    let path: Vec<_> = log
        .iter()
        .filter_map(|e| match e {
            LogEntry::Transition { from, to, .. } => Some((*from, *to)),
            _ => None,
        })
        .collect();
    assert_eq!(
        path,
        [
            ("Idle", "Search"),
            ("Search", "Approach"),
            ("Approach", "Engaged.Awaiting"),
            ("Engaged.Awaiting", "Engaged.Confirming"),
            ("Engaged.Confirming", "Following"),
        ]
    );
    let LogEntry::Transition { reason, t, .. } = &log
        .iter()
        .rev()
        .find(|e| matches!(e, LogEntry::Transition { .. }))
        .unwrap()
    else {
        unreachable!()
    };
    assert!(reason.contains("confirmed by OKAY"), "{reason}");
    assert!(*t > 0.0 && *t <= r.t);
    assert!(log.windows(2).all(|w| w[0].t() <= w[1].t()));
    assert!(r.m.drain_log().is_empty());
}

#[test]
fn remapped_gestures_take_effect() {
    let cfg = MissionConfig::from_toml_str("[gestures]\nYOU = \"back\"\n[engaged]\nconfirm = []\n").unwrap();
    let mut r = Rig::engaged(cfg);
    r.gesture(Gesture::You, Some(near()));
    assert_eq!(r.m.behaviour(), Some(Behaviour::Back));
    let c = r.hold_for(0.5, Gesture::None, Some(near()));
    assert!(surge(&c) < 0.0);
}

#[test]
fn a_held_stop_keeps_winning_over_a_restart() {
    // Found by the property tests: STOP used to fire once per run like the other gestures, so an
    // operator Start while the diver still showed STOP resumed the search.
    let mut r = Rig::following(MissionConfig::default());
    r.step(Gesture::Stop, Some(near()));
    assert_eq!(r.m.state_name(), "Stopped");
    r.send(Event::Operator(Operator::Start));
    for _ in 0..20 {
        assert!(!r.step(Gesture::Stop, Some(near())).is_motion());
        assert_ne!(r.m.state_name(), "Search");
    }
}

#[test]
fn failsafe_is_left_only_by_an_operator_start_once_inputs_are_live() {
    let mut r = Rig::following(MissionConfig::default());
    r.send(Event::NoDecision);
    assert_eq!(r.m.state_name(), "Failsafe");
    r.hold_for(1.0, Gesture::None, Some(near()));
    assert_eq!(r.m.state_name(), "Failsafe", "latched while inputs recovered");
    r.send(Event::Operator(Operator::Start));
    r.send(Event::NoDecision);
    r.tick();
    assert_eq!(r.m.state_name(), "Idle", "waits for the decision stream");
    r.step(Gesture::None, None);
    assert_eq!(r.m.state_name(), "Search");
}

#[test]
fn a_mission_can_move_to_the_control_thread() {
    fn send<T: Send + 'static>(_: &T) {}
    send(&Rig::new(MissionConfig::default()).m);
}
