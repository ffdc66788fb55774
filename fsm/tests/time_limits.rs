//! The states that may move the vehicle on their own do not last for ever: Search, Approach and Following
//! each end at their time limit (`search.timeout_s`, `approach.timeout_s`, `follow.max_s`), at the limit
//! and not before, into a state that holds. Also: an observation without a distance cue never makes the
//! vehicle close in.

mod common;

use common::*;
use diverlink_fsm::command::axis;
use diverlink_fsm::{Command, DiverBox, Event, Gesture, LogEntry, MissionConfig, Operator};

/// `(t, from, to, reason)` of every transition logged since the last drain.
fn transitions(r: &mut Rig) -> Vec<(f64, &'static str, &'static str, String)> {
    r.m.drain_log()
        .into_iter()
        .filter_map(|e| match e {
            LogEntry::Transition { t, from, to, reason } => Some((t, from, to, reason)),
            LogEntry::Note { .. } => None,
        })
        .collect()
}

/// When the rig entered `state` last (from its log, which this drains).
fn entered(r: &mut Rig, state: &str) -> f64 {
    transitions(r)
        .into_iter()
        .rev()
        .find(|e| e.2 == state)
        .unwrap_or_else(|| panic!("never entered {state}"))
        .0
}

/// How a state was left: the transition's time, target and reason, and the time and state of the tick
/// before.
struct Left {
    t: f64,
    to: &'static str,
    reason: String,
    tick_before: (f64, &'static str),
}

impl Left {
    /// Left on the first tick at or after `limit` seconds from `since`: at the limit, not before.
    fn at_the_limit(&self, since: f64, limit: f64) {
        let (before, _) = self.tick_before;
        assert!(
            self.t >= since + limit,
            "left at {}, before {since} + {limit}",
            self.t
        );
        assert!(
            before < since + limit,
            "still there at {before}, past {since} + {limit}"
        );
    }
}

/// Step with this observation until the state changes (at most `secs`).
fn until_it_leaves(r: &mut Rig, secs: f64, diver: Option<DiverBox>) -> Left {
    let state = r.m.state_name();
    let deadline = r.t + secs;
    while r.m.state_name() == state {
        assert!(r.t < deadline, "still in {state} after {secs} s");
        r.step(Gesture::None, diver);
    }
    let (tb, sb, _) = r.trace[r.trace.len() - 2];
    let (t, _, to, reason) = transitions(r).into_iter().find(|e| e.1 == state).expect("logged");
    assert_eq!(t, r.t, "left on the last tick");
    Left {
        t,
        to,
        reason,
        tick_before: (tb, sb),
    }
}

/// A diver whose hands alone are detected: a small box, no distance cue.
fn hands_only() -> DiverBox {
    DiverBox {
        cx: 0.6,
        cy: 0.5,
        w: 0.05,
        h: 0.05,
        scale: None,
    }
}

#[test]
fn a_search_that_finds_nobody_holds_for_the_operator_at_its_limit() {
    let mut cfg = MissionConfig::default();
    cfg.search.timeout_s = 7.0;
    let mut r = Rig::started(cfg);
    let since = entered(&mut r, "Search");
    let left = until_it_leaves(&mut r, 10.0, None);
    left.at_the_limit(since, 7.0);
    assert_eq!((left.tick_before.1, left.to), ("Search", "Stopped"));
    assert!(left.reason.contains("search.timeout_s"), "{}", left.reason);
    assert_eq!(r.m.command(), Command::Hold);
    // Neither a diver turning up nor her resume gesture lifts it: only the operator.
    r.hold_for(1.0, Gesture::None, Some(near()));
    r.gesture(Gesture::Okay, Some(near()));
    assert_eq!(r.m.state_name(), "Stopped");
    assert!(!r.m.command().is_motion());
    r.send(Event::Operator(Operator::Start));
    r.step(Gesture::None, None);
    assert_eq!(r.m.state_name(), "Search");
}

#[test]
fn a_search_reset_by_a_sighting_gets_its_full_time_again() {
    let mut cfg = MissionConfig::default();
    cfg.search.timeout_s = 5.0;
    cfg.lost.hold_s = 0.5;
    let mut r = Rig::started(cfg);
    r.hold_for(3.0, Gesture::None, None);
    // A diver seen and lost again: Approach, LostHold, then a fresh Search.
    r.hold_for(0.3, Gesture::None, Some(far()));
    assert_eq!(r.m.state_name(), "Approach");
    r.hold_for(3.0, Gesture::None, None);
    assert_eq!(r.m.state_name(), "Search");
    let since = entered(&mut r, "Search");
    until_it_leaves(&mut r, 6.0, None).at_the_limit(since, 5.0);
}

#[test]
fn an_approach_that_never_gets_close_holds_at_its_limit() {
    // A far diver who does not come nearer (the rig's observations do not move), and one seen by her
    // hands alone, who gives no distance at all.
    for diver in [far(), hands_only()] {
        let mut cfg = MissionConfig::default();
        cfg.approach.timeout_s = 4.0;
        let mut r = Rig::started(cfg);
        r.hold_for(0.3, Gesture::None, Some(diver));
        assert_eq!(r.m.state_name(), "Approach");
        let since = entered(&mut r, "Approach");
        let from = r.trace.len();
        let left = until_it_leaves(&mut r, 6.0, Some(diver));
        left.at_the_limit(since, 4.0);
        assert_eq!(
            (left.tick_before.1, left.to),
            ("Approach", "Engaged.Awaiting"),
            "{diver:?}"
        );
        assert!(left.reason.contains("approach.timeout_s"), "{}", left.reason);
        assert_eq!(r.m.command(), Command::Hold);
        let approach = &r.trace[from..r.trace.len() - 1];
        if diver.scale.is_none() {
            // Never closer, but still turning to keep her centred.
            assert!(approach.iter().all(|(.., c)| surge(c) <= 0.0), "{approach:?}");
            assert!(
                approach.iter().any(|(.., c)| c.wrench()[axis::YAW] > 0.0),
                "never turned to her"
            );
        } else {
            assert!(
                approach.iter().any(|(.., c)| surge(c) > 0.0),
                "never closed in on {diver:?}"
            );
        }
    }
}

#[test]
fn following_ends_at_its_limit_and_must_be_asked_for_again() {
    let mut cfg = MissionConfig::default();
    cfg.follow.max_s = 6.0;
    let mut r = Rig::following(cfg);
    let since = entered(&mut r, "Following");
    let left = until_it_leaves(&mut r, 8.0, Some(far()));
    left.at_the_limit(since, 6.0);
    assert_eq!((left.tick_before.1, left.to), ("Following", "Engaged.Awaiting"));
    assert!(left.reason.contains("follow.max_s"), "{}", left.reason);
    assert_eq!(r.m.command(), Command::Hold);
    // FOLLOW_ME + OKAY starts a new follow with a new limit.
    r.command(Gesture::FollowMe);
    assert_eq!(r.m.state_name(), "Following");
    let since = entered(&mut r, "Following");
    until_it_leaves(&mut r, 8.0, Some(far())).at_the_limit(since, 6.0);
}

#[test]
fn losing_the_distance_cue_while_following_stops_the_closing_in() {
    let mut r = Rig::following(MissionConfig::default());
    // Far: the follower closes in.
    assert!(surge(&r.hold_for(1.0, Gesture::None, Some(far()))) > 0.0);
    // The same diver, her pose lost: her hands alone give no distance, so no more forward surge, at once.
    for _ in 0..40 {
        let c = r.step(Gesture::None, Some(hands_only()));
        assert!(surge(&c) <= 0.0, "{c:?}");
        assert_eq!(r.m.state_name(), "Following");
    }
}
