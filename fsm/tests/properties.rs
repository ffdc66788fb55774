//! Property tests: rules that must hold after every event of any event sequence.

use diverlink_fsm::command::axis;
use diverlink_fsm::{DiverBox, Event, Gesture, LogEntry, Mission, MissionConfig, Operator, VehicleStatus};
use proptest::prelude::*;

#[derive(Debug, Clone)]
enum Op {
    Tick(f64),
    Decide(Gesture, f32),
    /// The same gesture decided several times in a row, each followed by a tick (a held gesture).
    Hold(Gesture, u8),
    /// One quiet control period as the run loop makes it: live link, a NONE decision, this diver
    /// observation, and a tick `dt` later.
    Period(f64, Option<DiverBox>),
    NoDecision,
    Diver(Option<DiverBox>),
    Link(bool),
    Start,
    Abort,
}

fn gesture() -> impl Strategy<Value = Gesture> {
    prop_oneof![
        4 => Just(Gesture::None),
        3 => Just(Gesture::Okay),
        2 => Just(Gesture::FollowMe),
        1 => Just(Gesture::Stop),
        2 => (0..12usize).prop_map(|i| Gesture::ALL[i]),
    ]
}

fn diver_box() -> impl Strategy<Value = Option<DiverBox>> {
    // The distance cue: usually the box's own size, sometimes another size (a box spanning more or less
    // than the body), sometimes none (hands only).
    let scaled =
        (0.0..=1.0f64, 0.0..=1.0f64, 0.02..0.7f64, 0..4u8, 0.02..0.7f64).prop_map(|(cx, cy, s, k, o)| {
            let scale = match k {
                0 => None,
                1 => Some(o),
                _ => Some(s),
            };
            Some(DiverBox {
                cx,
                cy,
                w: s,
                h: s,
                scale,
            })
        });
    prop_oneof![
        1 => Just(None),
        4 => scaled,
        // Occasionally garbage: it must be rejected, not acted on.
        1 => (-1.0..2.0f64).prop_map(|v| Some(DiverBox { cx: v, cy: f64::NAN, w: v, h: 0.2, scale: Some(v) })),
    ]
}

fn op() -> impl Strategy<Value = Op> {
    prop_oneof![
        8 => (0.0..0.4f64).prop_map(Op::Tick),
        4 => (gesture(), 0.0..=1.0f32).prop_map(|(g, c)| Op::Decide(g, c)),
        4 => (gesture(), 1..8u8).prop_map(|(g, n)| Op::Hold(g, n)),
        1 => Just(Op::NoDecision),
        5 => diver_box().prop_map(Op::Diver),
        4 => prop_oneof![9 => Just(true), 1 => Just(false)].prop_map(Op::Link),
        1 => Just(Op::Start),
        1 => Just(Op::Abort),
    ]
}

/// A diver who mostly stays in view and signals now and then, with the inputs live: sequences that
/// reach the deep states (Following) and stay there long enough to meet their time limits.
fn calm_op() -> impl Strategy<Value = Op> {
    let signal = prop_oneof![
        Just(Gesture::None),
        Just(Gesture::FollowMe),
        Just(Gesture::Okay),
        Just(Gesture::Me),
        Just(Gesture::Level),
    ];
    prop_oneof![
        12 => (0.02..0.3f64, diver_box()).prop_map(|(dt, b)| Op::Period(dt, b)),
        3 => (signal, 1..8u8).prop_map(|(g, n)| Op::Hold(g, n)),
        1 => (gesture(), 1..4u8).prop_map(|(g, n)| Op::Hold(g, n)),
        1 => (0.0..0.4f64).prop_map(Op::Tick),
    ]
}

fn config() -> impl Strategy<Value = MissionConfig> {
    config_with_limits(1.0..8.0)
}

fn config_with_limits(limits: std::ops::Range<f64>) -> impl Strategy<Value = MissionConfig> {
    // Time limits short enough for a sequence of a few hundred events to reach them.
    let limits = (limits.clone(), limits.clone(), limits);
    (1..4u32, 1..3u32, any::<bool>(), 0.0..0.3f64, limits).prop_map(
        |(persistence, stop_p, confirm, backoff, (search, approach, follow))| {
            let mut c = MissionConfig::default();
            c.decisions.persistence = persistence;
            // STOP may not need a longer run than the other gestures (validated).
            c.stop.persistence = stop_p.min(persistence);
            c.follow.max_backoff = backoff;
            c.search.acquire_count = 1;
            c.search.timeout_s = search;
            c.approach.timeout_s = approach;
            c.follow.max_s = follow;
            if !confirm {
                c.engaged.confirm.clear();
            }
            c
        },
    )
}

/// The time limit of a state that has one, with the word its timeout reason names it by.
fn time_limit(state: &str, cfg: &MissionConfig) -> Option<(f64, &'static str)> {
    match state {
        "Search" => Some((cfg.search.timeout_s, "search.timeout_s")),
        "Approach" => Some((cfg.approach.timeout_s, "approach.timeout_s")),
        "Following" => Some((cfg.follow.max_s, "follow.max_s")),
        _ => None,
    }
}

/// What the test itself knows about the inputs, independently of the mission.
#[derive(Default)]
struct Shadow {
    now: f64,
    last_decision: Option<f64>,
    stalled: bool,
    vehicle: Option<(bool, f64)>,
    diver: Option<(DiverBox, f64)>,
    /// (gesture, consecutive confident decisions of it)
    run: (Option<Gesture>, u32),
    /// When the mission entered its current state.
    entered: f64,
}

const LINK: VehicleStatus = VehicleStatus {
    armed: true,
    mode: Some(2),
    link_alive: true,
    overridden: false,
};

fn check(m: &mut Mission, sh: &mut Shadow, ev: &Event, cfg: &MissionConfig) -> Result<(), TestCaseError> {
    let before = m.state_name();
    let fresh_before = !sh.stalled
        && sh
            .last_decision
            .is_some_and(|t| sh.now - t <= cfg.inputs.decision_timeout_s);
    m.handle(ev);
    let after = m.state_name();
    let c = m.command();
    let w = c.wrench();
    let ctx = format!("event {ev:?}: {before} -> {after}, {c:?}");

    // Saturation and the speed cap, in every state.
    let max = cfg.limits.max.to_wrench().map(|v| v.min(cfg.limits.speed_cap));
    for i in 0..6 {
        prop_assert!(
            w[i].is_finite() && w[i].abs() <= max[i] + 1e-12,
            "axis {i} over its cap: {ctx}"
        );
    }
    // No motion outside the active states.
    if matches!(after, "Idle" | "Stopped" | "Failsafe") {
        prop_assert!(!c.is_motion(), "motion while {after}: {ctx}");
    }
    // No motion without a recent decision stream or a live vehicle link.
    let fresh = !sh.stalled
        && sh
            .last_decision
            .is_some_and(|t| sh.now - t <= cfg.inputs.decision_timeout_s);
    let link = sh
        .vehicle
        .is_some_and(|(alive, t)| alive && sh.now - t <= cfg.inputs.vehicle_timeout_s);
    if !fresh || !link {
        prop_assert!(!c.is_motion(), "motion with fresh={fresh} link={link}: {ctx}");
    }
    // Never forward when the diver's (current) apparent size is at or beyond the stand-off size, or
    // unknown.
    if let Some((b, t)) = sh.diver
        && sh.now - t <= cfg.inputs.diver_timeout_s
        && b.scale.is_none_or(|s| s >= cfg.follow.standoff_size)
    {
        prop_assert!(
            w[axis::SURGE] <= 0.0,
            "forward inside the stand-off or without a distance cue: {ctx}"
        );
    }
    prop_assert!(
        w[axis::SURGE] >= -cfg.follow.max_backoff.max(cfg.motion.surge_speed) - 1e-12,
        "{ctx}"
    );

    // Consecutive confident decisions of this gesture, counted as the mission's gate should.
    let run = match ev {
        Event::Decision {
            gesture, confidence, ..
        } => {
            let min = if *gesture == Gesture::Stop {
                cfg.stop.min_confidence
            } else {
                cfg.decisions.min_confidence
            };
            let confident = *gesture != Gesture::None && confidence.is_finite() && *confidence >= min;
            if !confident {
                0
            } else if fresh_before && sh.run.0 == Some(*gesture) {
                sh.run.1 + 1
            } else {
                1
            }
        }
        _ => 0,
    };
    match ev {
        Event::Decision {
            gesture: Gesture::Stop,
            ..
        } if run >= cfg.stop.persistence && !matches!(before, "Idle" | "Failsafe") => {
            prop_assert_eq!(after, "Stopped", "STOP did not win: {}", ctx);
        }
        Event::Operator(Operator::Abort) if before != "Failsafe" => {
            prop_assert_eq!(after, "Stopped", "abort did not win: {}", ctx);
        }
        _ => {}
    }
    // Persistence: entering Confirming or starting a behaviour from Awaiting needs `persistence`
    // consecutive confident decisions of the gesture; starting from Confirming needs the confirm gesture.
    if let Event::Decision { gesture, .. } = ev {
        if before == "Engaged.Awaiting" && after != before && after != "Stopped" {
            prop_assert!(
                run >= cfg.decisions.persistence,
                "started on a run of {run}: {ctx}"
            );
        }
        if before == "Engaged.Confirming" && matches!(after, "Engaged.Executing" | "Following") {
            prop_assert_eq!(
                *gesture,
                cfg.engaged.confirm_gesture,
                "started without confirmation: {}",
                ctx
            );
            prop_assert!(
                run >= cfg.decisions.persistence,
                "confirmed on a run of {run}: {ctx}"
            );
        }
        if before == "Engaged.Awaiting" && matches!(after, "Engaged.Executing" | "Following") {
            let b = cfg.behaviour(*gesture);
            prop_assert!(!cfg.needs_confirmation(b), "{b} skipped its confirmation: {ctx}");
        }
        sh.run = if run > 0 { (Some(*gesture), run) } else { (None, 0) };
    }
    // Every transition in the log is stamped with the mission's current time; a state left on its time
    // limit was left at the limit, not before.
    for e in m.drain_log() {
        if let LogEntry::Transition { t, from, reason, .. } = e {
            prop_assert_eq!(t, sh.now, "{}", ctx);
            if let Some((limit, key)) = time_limit(from, cfg)
                && reason.contains(key)
            {
                prop_assert!(t >= sh.entered + limit, "left {from} early ({reason}): {ctx}");
            }
        }
    }
    // ... and no state with a time limit outlasts it.
    if after != before {
        sh.entered = sh.now;
    }
    if let Some((limit, _)) = time_limit(after, cfg) {
        prop_assert!(
            sh.now < sh.entered + limit,
            "{after} since {} outlasted its limit {limit} s: {ctx}",
            sh.entered
        );
    }
    Ok(())
}

fn run(cfg: MissionConfig, ops: Vec<Op>) -> Result<(), TestCaseError> {
    let mut m = Mission::new(cfg.clone()).unwrap();
    let mut sh = Shadow::default();
    let mut events = vec![
        Event::Vehicle(LINK),
        Event::Decision {
            gesture: Gesture::None,
            confidence: 0.9,
            fired: None,
        },
        Event::Operator(Operator::Start),
        Event::Tick { now: 0.0 },
    ];
    for op in ops {
        match op {
            Op::Tick(dt) => events.push(Event::Tick { now: sh.now + dt }),
            Op::Decide(g, c) => events.push(Event::Decision {
                gesture: g,
                confidence: c,
                fired: None,
            }),
            Op::Hold(g, n) => {
                // The events are only applied (and `sh.now` moved) after this op: count time here.
                let mut now = sh.now;
                for _ in 0..n {
                    now += 0.05;
                    events.push(Event::Decision {
                        gesture: g,
                        confidence: 0.95,
                        fired: None,
                    });
                    events.push(Event::Tick { now });
                }
            }
            Op::Period(dt, b) => events.extend([
                Event::Vehicle(LINK),
                Event::Decision {
                    gesture: Gesture::None,
                    confidence: 0.9,
                    fired: None,
                },
                Event::Diver(b),
                Event::Tick { now: sh.now + dt },
            ]),
            Op::NoDecision => events.push(Event::NoDecision),
            Op::Diver(b) => events.push(Event::Diver(b)),
            Op::Link(alive) => events.push(Event::Vehicle(VehicleStatus {
                link_alive: alive,
                ..LINK
            })),
            Op::Start => events.push(Event::Operator(Operator::Start)),
            Op::Abort => events.push(Event::Operator(Operator::Abort)),
        }
        for ev in events.drain(..) {
            if let Event::Tick { now } = ev {
                sh.now = now;
            }
            check(&mut m, &mut sh, &ev, &cfg)?;
            match ev {
                Event::Decision { .. } => {
                    sh.last_decision = Some(sh.now);
                    sh.stalled = false;
                }
                Event::NoDecision => {
                    sh.stalled = true;
                    sh.run = (None, 0);
                }
                Event::Vehicle(s) => sh.vehicle = Some((s.link_alive, sh.now)),
                Event::Diver(b) => sh.diver = b.filter(|b| b.is_valid()).map(|b| (b, sh.now)),
                _ => {}
            }
        }
    }
    Ok(())
}

proptest! {
    // Bounded so the suite runs in about a second; PROPTEST_CASES raises it for a longer hunt.
    #![proptest_config(ProptestConfig { cases: 256, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn safety_rules_hold_for_any_event_sequence(cfg in config(), ops in prop::collection::vec(op(), 1..200)) {
        run(cfg, ops)?;
    }

    #[test]
    fn safety_rules_and_time_limits_hold_with_a_diver_in_view(
        cfg in config_with_limits(1.0..3.0),
        ops in prop::collection::vec(calm_op(), 1..300),
    ) {
        run(cfg, ops)?;
    }
}

/// The generator must actually reach the deep states, or the properties above prove little.
#[test]
fn random_sequences_reach_every_state() {
    use proptest::strategy::ValueTree;
    use proptest::test_runner::TestRunner;
    use std::collections::BTreeSet;

    let mut runner = TestRunner::deterministic();
    let mut seen = BTreeSet::new();
    for _ in 0..256 {
        let ops = prop::collection::vec(op(), 1..200)
            .new_tree(&mut runner)
            .unwrap()
            .current();
        let mut cfg = MissionConfig::default();
        cfg.search.acquire_count = 1;
        let mut m = Mission::new(cfg).unwrap();
        let mut now = 0.0;
        for ev in [
            Event::Vehicle(LINK),
            Event::Operator(Operator::Start),
            Event::Tick { now },
        ] {
            m.handle(&ev);
        }
        for op in ops {
            let evs: Vec<Event> = match op {
                Op::Tick(dt) => vec![Event::Tick { now: now + dt }],
                Op::Decide(g, c) => vec![Event::Decision {
                    gesture: g,
                    confidence: c,
                    fired: None,
                }],
                Op::Hold(g, n) => (0..n)
                    .flat_map(|i| {
                        [
                            Event::Decision {
                                gesture: g,
                                confidence: 0.95,
                                fired: None,
                            },
                            Event::Tick {
                                now: now + 0.05 * (i + 1) as f64,
                            },
                        ]
                    })
                    .collect(),
                Op::Period(dt, b) => vec![
                    Event::Vehicle(LINK),
                    Event::Decision {
                        gesture: Gesture::None,
                        confidence: 0.9,
                        fired: None,
                    },
                    Event::Diver(b),
                    Event::Tick { now: now + dt },
                ],
                Op::NoDecision => vec![Event::NoDecision],
                Op::Diver(b) => vec![Event::Diver(b)],
                Op::Link(a) => vec![Event::Vehicle(VehicleStatus {
                    link_alive: a,
                    ..LINK
                })],
                Op::Start => vec![Event::Operator(Operator::Start)],
                Op::Abort => vec![Event::Operator(Operator::Abort)],
            };
            for ev in evs {
                if let Event::Tick { now: t } = ev {
                    now = t;
                }
                m.handle(&ev);
                seen.insert(m.state_name());
            }
        }
    }
    for s in [
        "Search",
        "Approach",
        "Engaged.Awaiting",
        "Engaged.Confirming",
        "Engaged.Executing",
        "Following",
        "LostHold",
        "Stopped",
        "Failsafe",
    ] {
        assert!(seen.contains(s), "never reached {s}; reached {seen:?}");
    }
}
