//! What the ArduSub link does about the vehicle itself, against a real pymavlink peer on loopback
//! (`tests/peers/vehicle.py`): its silence (link loss, neutral thrust, disarming after arming), a vehicle
//! that leaves the mode or is disarmed by its pilot, its throttle parameters and their fallbacks.
//!
//! Needs `DIVERLINK_PYTHON` (set by `source .venv/diverlink.env` after `bash scripts/setup.sh`); without
//! it every test here fails with that instruction.

use crate::peer;

use std::time::{Duration, Instant};

use crate::link_common::{assert_well_formed, hold, udpout};
use diverlink::ardusub::{Link, LinkError, LinkStatus, Mode, Options, Override, ThrottleParams};
use diverlink::fsm::{Command, Event, Gesture, Mission, MissionConfig, Operator};
use peer::{Peer, Transcript, median_gap, unix_now};

#[test]
fn vehicle_silence_is_link_loss_failsafe_and_neutral() {
    let peer = Peer::start(&["--vehicle", "--duration", "10", "--silent-after", "2.0"]);
    let opts = Options {
        control_hz: 10.0,
        vehicle_timeout: Duration::from_secs(1),
        ..Options::default()
    };
    let link = Link::connect(&udpout(&peer), opts).expect("connect");
    link.wait_for_vehicle(Duration::from_secs(5)).expect("vehicle");
    link.arm().expect("arm");
    link.set_mode(Mode::AltHold).expect("ALT_HOLD");

    // The mission drives the link: Start, a live decision stream, Search turns in place.
    let mut watched = Watched::new();
    let t0 = Instant::now();
    let mut lost_at = None;
    while t0.elapsed() < Duration::from_secs(5) {
        watched.step(&link, t0.elapsed().as_secs_f64());
        link.set_command(watched.mission.command());
        if lost_at.is_none() && !link.status().link_alive {
            lost_at = Some(unix_now());
        }
        std::thread::sleep(Duration::from_millis(30));
    }
    let final_command = watched.mission.command();
    let states = watched.states;
    let stats = link.stats();
    link.close();
    let t = peer.finish();
    assert_well_formed(&t);

    let silent_from = t.silent_from.expect("the peer went silent");
    let lost_at = lost_at.expect("link loss detected");
    let detect = lost_at - silent_from;
    // The timeout runs from the last heartbeat heard: never before it ends, soon after. That heartbeat
    // is due up to 1 s before the silence, but a peer slowed by a loaded machine may send it later
    // or skip it, so the silence itself only bounds the detection from above.
    let last_heartbeat = t.last_heartbeat.expect("the peer's last heartbeat time");
    let since_heartbeat = lost_at - last_heartbeat;
    assert!(
        (0.95..=1.5).contains(&since_heartbeat),
        "link loss seen {since_heartbeat:.2} s after the last heartbeat (timeout 1 s)"
    );
    assert!(
        detect <= 1.2,
        "link loss seen {detect:.2} s after the vehicle fell silent"
    );
    assert!(states.contains(&"Search"), "mission states {states:?}");
    assert_eq!(states.last(), Some(&"Failsafe"), "mission states {states:?}");
    assert!(!final_command.is_motion(), "{final_command:?}");

    let mcs = t.gcs("MANUAL_CONTROL");
    let searching: Vec<_> = mcs
        .iter()
        .filter(|r| r.t < silent_from && r.int("r") != 0)
        .collect();
    assert!(!searching.is_empty(), "Search sent no yaw before the silence");
    let after: Vec<_> = mcs.iter().filter(|r| r.t > lost_at + 0.1).collect();
    assert!(
        after.len() >= 10,
        "the link stopped sending after link loss ({} messages)",
        after.len()
    );
    assert!(after.iter().all(|r| r.is_neutral()), "motion after link loss");
    // The stream kept its rate through the loss (10 Hz).
    let gap = median_gap(&mcs.iter().map(|r| r.t).collect::<Vec<_>>());
    assert!((0.09..=0.11).contains(&gap), "{gap}");
    assert!(stats.vehicle_heartbeats >= 2);
}

#[test]
fn the_link_fails_safe_on_its_own_when_the_caller_stops() {
    let peer = Peer::start(&["--vehicle", "--duration", "6"]);
    let opts = Options {
        control_hz: 20.0,
        command_timeout: Duration::from_millis(300),
        ..Options::default()
    };
    let link = Link::connect(&udpout(&peer), opts).expect("connect");
    link.wait_for_vehicle(Duration::from_secs(5)).expect("vehicle");
    link.set_command(Command::Wrench {
        wrench: [0.0, 0.0, 0.0, 0.0, 0.0, 0.5],
    });
    let set_at = unix_now();
    std::thread::sleep(Duration::from_millis(1000));
    let stats = link.stats();
    link.close();
    let t = peer.finish();
    let mcs = t.gcs("MANUAL_CONTROL");
    let turning: Vec<_> = mcs.iter().filter(|r| r.int("r") == 500).collect();
    assert!(!turning.is_empty(), "the command was never sent");
    let last = turning.last().unwrap().t - set_at;
    assert!(
        last <= 0.3 + 0.06,
        "still turning {last:.3} s after the last update"
    );
    assert!(mcs.iter().filter(|r| r.t > set_at + 0.4).all(|r| r.is_neutral()));
    assert!(stats.failsafe_neutral_sent >= 10, "{stats:?}");
}

// ---- the vehicle's own state (issue #10 item 5) ----

/// A mission watching `link.status()`, stepped as `diverlink run` steps it: a tick, the vehicle's status, a
/// live decision stream of None, and the operator's Start on the first step; the states it passes
/// through, in order.
struct Watched {
    mission: Mission,
    states: Vec<&'static str>,
}

impl Watched {
    fn new() -> Watched {
        Watched {
            mission: Mission::new(MissionConfig::default()).expect("default mission"),
            states: Vec::new(),
        }
    }

    fn step(&mut self, link: &Link, now: f64) {
        let mission = &mut self.mission;
        mission.handle(&Event::Tick { now });
        mission.handle(&Event::Vehicle(link.status()));
        mission.handle(&Event::Decision {
            gesture: Gesture::None,
            confidence: 0.9,
            fired: None,
        });
        if self.states.is_empty() {
            mission.handle(&Event::Operator(Operator::Start));
        }
        let name = mission.state_name();
        if self.states.last() != Some(&name) {
            self.states.push(name);
        }
    }
}

/// Drive `link` with `motion` for `d` while a mission watches `link.status()`; returns the mission's states
/// in order.
fn drive_and_watch(link: &Link, motion: Command, d: Duration) -> Vec<&'static str> {
    let mut watched = Watched::new();
    let t0 = Instant::now();
    while t0.elapsed() < d {
        watched.step(link, t0.elapsed().as_secs_f64());
        // The caller keeps asking for motion: the link alone must stop it.
        link.set_command(motion);
        std::thread::sleep(Duration::from_millis(20));
    }
    watched.states
}

const CLIMB_AND_TURN: Command = Command::Wrench {
    wrench: [0.0, 0.0, 0.5, 0.0, 0.0, 0.3],
};

/// After the vehicle announces `at` (Unix s) a state it was not asked for: from 0.5 s on (in fact from one
/// control period on), only neutral sticks, and no mode request at all.
fn assert_neutral_after(t: &Transcript, at: f64) {
    let mcs = t.gcs("MANUAL_CONTROL");
    assert!(
        mcs.iter().any(|r| r.t < at && !r.is_neutral()),
        "no motion before the vehicle changed"
    );
    let after: Vec<_> = mcs.iter().filter(|r| r.t > at + 0.5).collect();
    assert!(after.len() >= 20, "the stream stopped: {}", after.len());
    assert!(after.iter().all(|r| r.is_neutral()), "motion 0.5 s after");
    let late_motion = mcs
        .iter()
        .filter(|r| r.t > at && !r.is_neutral())
        .map(|r| r.t - at)
        .fold(0.0, f64::max);
    // In fact the next control tick (50 ms) already sends neutral; the margin is for a loaded machine.
    assert!(late_motion <= 0.2, "motion {late_motion:.3} s after");
    assert!(t.gcs("SET_MODE").is_empty(), "SET_MODE sent");
    assert!(
        t.gcs("COMMAND_LONG")
            .iter()
            .all(|r| r.int("command") != 176 || r.t < at),
        "a mode request after the vehicle left the mode"
    );
}

/// Arm the vehicle of `peer`, set ALT_HOLD and climb and turn for 3 s under a watching mission, however
/// the vehicle changes meanwhile: the mission's states, the link's status at the end, the transcript.
fn armed_in_alt_hold_and_driven(peer: Peer) -> (Vec<&'static str>, LinkStatus, Transcript) {
    let opts = Options {
        control_hz: 20.0,
        ..Options::default()
    };
    let link = Link::connect(&udpout(&peer), opts).expect("connect");
    link.wait_for_vehicle(Duration::from_secs(5)).expect("vehicle");
    link.arm().expect("arm");
    link.set_mode(Mode::AltHold).expect("ALT_HOLD");
    let states = drive_and_watch(&link, CLIMB_AND_TURN, Duration::from_millis(3000));
    let s = link.link_status();
    link.close();
    (states, s, peer.finish())
}

#[test]
fn a_vehicle_that_leaves_alt_hold_gets_only_neutral_and_no_mode_requests() {
    // ArduSub drops to MANUAL on a depth-sensor failure; the peer does it 1 s after ALT_HOLD.
    let peer = Peer::start(&["--vehicle", "--switch-mode-after", "1.0", "--duration", "12"]);
    let (states, s, t) = armed_in_alt_hold_and_driven(peer);
    let at = t.event("mode").expect("the vehicle changed mode");
    assert_neutral_after(&t, at);
    assert_eq!(
        s.overridden,
        Some(Override::ModeChanged {
            commanded: 2,
            reported: 19
        })
    );
    assert_eq!(s.stats.vehicle_overrides, 1, "{:?}", s.stats);
    assert!(s.stats.failsafe_neutral_sent >= 20, "{:?}", s.stats);
    assert!(s.vehicle().overridden);
    assert!(states.contains(&"Search"), "{states:?}");
    assert_eq!(states.last(), Some(&"Failsafe"), "{states:?}");
    // Whoever has the vehicle now keeps it: no mode request, and no disarm on close either.
    assert_eq!(t.commands(), vec![(400, 1, 0), (176, 1, 2)]);
}

#[test]
fn a_vehicle_disarmed_by_its_pilot_gets_only_neutral() {
    let peer = Peer::start(&["--vehicle", "--disarm-after", "1.5", "--duration", "12"]);
    let (states, s, t) = armed_in_alt_hold_and_driven(peer);
    let at = t.event("disarmed").expect("the vehicle disarmed");
    assert_neutral_after(&t, at);
    assert_eq!(s.overridden, Some(Override::Disarmed));
    assert_eq!(states.last(), Some(&"Failsafe"), "{states:?}");
    // Its pilot disarmed it: the link does not disarm it again on close, nor re-arm it.
    assert_eq!(t.commands(), vec![(400, 1, 0), (176, 1, 2)]);
}

// ---- heave in ArduSub's units (item 6) ----

#[test]
fn the_vehicles_throttle_parameters_decide_the_heave() {
    // Not ArduSub's defaults: a wider dead zone (THR_DZ 150) and slower pilot speeds. At gain 0.5 the old
    // fixed map (dead zone 250 z) would put a small heave at z 753, inside this vehicle's dead zone.
    let peer = Peer::start(&[
        "--vehicle",
        "--param",
        "THR_DZ=150",
        "--param",
        "PILOT_SPEED_UP=200",
        "--param",
        "PILOT_SPEED_DN=80",
        "--param",
        "PILOT_ACCEL_Z=50",
        "--duration",
        "12",
    ]);
    let opts = Options {
        control_hz: 20.0,
        ..Options::default()
    };
    let link = Link::connect(&udpout(&peer), opts).expect("connect");
    link.wait_for_vehicle(Duration::from_secs(5)).expect("vehicle");
    let engaged = link.engage(Mode::AltHold, true).expect("engage");
    assert_eq!(
        engaged.params.state,
        diverlink::ardusub::params::ParamsState::Complete,
        "{}",
        engaged.params.describe()
    );
    let expected = ThrottleParams {
        thr_dz: 150,
        pilot_speed_up: 200,
        pilot_speed_dn: 80,
        pilot_accel_z: 50,
        ..ThrottleParams::default()
    };
    assert_eq!(engaged.throttle, expected);
    assert_eq!(link.control_map().vehicle, expected);
    let heave = |h: f64| Command::Wrench {
        wrench: [0.0, 0.0, h, 0.0, 0.0, 0.0],
    };
    for h in [0.01, 0.45, -0.45] {
        hold(&link, heave(h), Duration::from_millis(400));
    }
    link.set_command(Command::Neutral);
    link.disarm().expect("disarm");
    link.close();
    let t = peer.finish();
    // Mid stick is control_in 480, the dead zone 330..630; full up (PWM 1700, control_in 740) climbs
    // 200 * 110 / 370 = 59.5 cm/s, full down (control_in 220) descends 80 * 110 / 330 = 26.7 cm/s.
    // 0.01 up (0.59 cm/s) needs control_in 632: PWM 1617, z 793 (792 gives 631: 0.54 cm/s).
    // 0.45 up (26.8 cm/s) needs control_in 680: PWM 1654, z 885 (884 gives 679: 26.5 cm/s).
    // 0.45 down (12.0 cm/s) needs control_in 280: PWM 1346, z 117 (118 gives 281: 11.9 cm/s).
    let mut zs: Vec<i64> = t.gcs("MANUAL_CONTROL").iter().map(|r| r.int("z")).collect();
    zs.dedup();
    assert_eq!(zs, vec![500, 793, 885, 117, 500], "{zs:?}");
    for r in t.gcs("MANUAL_CONTROL") {
        // The peer's own model of ArduSub agrees with the link's, message by message.
        let climb = r.climb.expect("climb");
        let ours = expected.climb_rate_cms(r.int("z") as i16);
        assert!(
            (climb - ours).abs() < 1e-3,
            "z {}: peer {climb}, link {ours}",
            r.int("z")
        );
    }
    let climb_at = |z| {
        t.gcs("MANUAL_CONTROL")
            .iter()
            .find(|r| r.int("z") == z)
            .and_then(|r| r.climb)
            .unwrap()
    };
    assert!(climb_at(793) > 0.0 && climb_at(793) < 2.0);
    assert!((26.75..27.5).contains(&climb_at(885)));
    assert!((-12.5..=-12.0).contains(&climb_at(117)));
    let asked: Vec<String> = t
        .gcs("PARAM_REQUEST_READ")
        .iter()
        .map(|r| r.fields["param_id"].as_str().unwrap_or_default().to_string())
        .collect();
    for name in diverlink::ardusub::params::names() {
        assert!(asked.iter().any(|a| a == name), "{name} never asked: {asked:?}");
    }
}

#[test]
fn unanswered_parameters_fall_back_to_ardusub_defaults_and_say_so() {
    let peer = Peer::start(&["--vehicle", "--no-params", "--duration", "10"]);
    let opts = Options {
        param_timeout: Duration::from_millis(1200),
        ..Options::default()
    };
    let link = Link::connect(&udpout(&peer), opts).expect("connect");
    link.wait_for_vehicle(Duration::from_secs(5)).expect("vehicle");
    let t0 = Instant::now();
    let engaged = link.engage(Mode::AltHold, false).expect("engage");
    assert!(t0.elapsed() >= Duration::from_millis(1000), "{:?}", t0.elapsed());
    assert_eq!(
        engaged.params.state,
        diverlink::ardusub::params::ParamsState::TimedOut
    );
    assert_eq!(engaged.throttle, ThrottleParams::default());
    let said = engaged.params.describe();
    assert!(said.contains("ArduSub defaults for THR_DZ"), "{said}");
    assert_eq!(
        diverlink::ardusub::to_manual_control(
            &diverlink::fsm::Wrench::from_row_slice(&[0.0, 0.0, 0.33, 0.0, 0.0, 0.0]),
            &link.control_map()
        )
        .z,
        795
    );
    link.close();
    let t = peer.finish();
    // Asked for every name, again until the timeout.
    let asked: Vec<String> = t
        .gcs("PARAM_REQUEST_READ")
        .iter()
        .map(|r| r.fields["param_id"].as_str().unwrap_or_default().to_string())
        .collect();
    for name in diverlink::ardusub::params::names() {
        let n = asked.iter().filter(|a| *a == name).count();
        assert!(n >= 2, "{name} asked {n} times");
    }
}

#[test]
fn a_flood_of_empty_datagrams_does_not_look_like_link_loss() {
    let peer = Peer::start(&["--vehicle", "--flood-empty", "2000", "--duration", "10"]);
    let opts = Options {
        vehicle_timeout: Duration::from_millis(1500),
        ..Options::default()
    };
    let link = Link::connect(&udpout(&peer), opts).expect("connect");
    link.wait_for_vehicle(Duration::from_secs(5)).expect("vehicle");
    let end = Instant::now() + Duration::from_millis(4000);
    let mut lost = 0;
    while Instant::now() < end {
        lost += usize::from(!link.link_status().link_alive);
        std::thread::sleep(Duration::from_millis(20));
    }
    let s = link.link_status();
    link.close();
    let t = peer.finish();
    let flood = t.summary_int("side_sent") as u64;
    assert!(flood >= 4000, "{flood} empty datagrams");
    assert_eq!(lost, 0, "the link looked lost during the flood: {:?}", s.stats);
    assert!(s.stats.vehicle_heartbeats >= 4, "{:?}", s.stats);
    // Every empty datagram was read and judged (from the wrong address) rather than slept on.
    assert!(s.stats.foreign_source >= flood * 9 / 10, "{:?}", s.stats);
}

#[test]
fn link_loss_after_arming_disarms_a_vehicle_that_still_hears_us() {
    // The vehicle stops talking 1.5 s in, but still acts on what it hears.
    let peer = Peer::start(&[
        "--vehicle",
        "--silent-after",
        "1.5",
        "--obey-while-silent",
        "--duration",
        "12",
    ]);
    let opts = Options {
        vehicle_timeout: Duration::from_secs(1),
        loss_disarm_after: Some(Duration::from_millis(500)),
        ..Options::default()
    };
    let link = Link::connect(&udpout(&peer), opts).expect("connect");
    link.wait_for_vehicle(Duration::from_secs(5)).expect("vehicle");
    link.arm().expect("arm");
    link.set_mode(Mode::AltHold).expect("ALT_HOLD");
    hold(&link, Command::Hold, Duration::from_millis(4000));
    let closed_at = unix_now();
    let stats = link.stats();
    link.close();
    let t = peer.finish();
    let silent = t.silent_from.expect("went silent");
    let disarms: Vec<f64> = t
        .gcs("COMMAND_LONG")
        .iter()
        .filter(|r| r.int("command") == 400 && r.float("param1") == 0.0)
        .map(|r| r.t)
        .collect();
    let first = *disarms.first().expect("no disarm after link loss");
    // Timeout 1 s from the last heartbeat heard, then 0.5 s: never sooner. That heartbeat is due at most
    // 1 s before the silence (a loaded peer may send it later or skip it), which bounds the disarm above.
    let last_heartbeat = t.last_heartbeat.expect("the peer's last heartbeat time");
    assert!(
        first > last_heartbeat + 1.4,
        "disarm {:.2} s after the last heartbeat",
        first - last_heartbeat
    );
    assert!(
        first < silent + 1.5 + 0.3,
        "disarm {:.2} s after the silence",
        first - silent
    );
    assert!(first < closed_at, "the disarm came only with close");
    assert!(stats.disarms_unconfirmed >= 1, "{stats:?}");
    assert_eq!(t.summary["armed"], false, "the vehicle is still armed");
}

#[test]
fn a_failure_between_arming_and_the_first_command_disarms() {
    // The mode never changes: engage arms, fails on ALT_HOLD, and disarms before returning the error.
    let peer = Peer::start(&["--vehicle", "--ignore-mode", "--duration", "10"]);
    let opts = Options {
        confirm_timeout: Duration::from_millis(1500),
        ..Options::default()
    };
    let link = Link::connect(&udpout(&peer), opts).expect("connect");
    link.wait_for_vehicle(Duration::from_secs(5)).expect("vehicle");
    let err = link
        .engage(Mode::AltHold, true)
        .expect_err("ALT_HOLD never shows");
    let msg = err.to_string();
    assert!(matches!(err, LinkError::NotEngaged { .. }), "{msg}");
    assert!(
        msg.contains("ALT_HOLD") && msg.contains("disarmed again"),
        "{msg}"
    );
    assert!(!link.status().armed);
    link.close();
    let t = peer.finish();
    assert_eq!(t.commands(), vec![(400, 1, 0), (176, 1, 2), (400, 0, 0)]);
    assert_eq!(t.summary["armed"], false);

    // Armed and in ALT_HOLD, then the caller fails before its first command and drops the link.
    let peer = Peer::start(&["--vehicle", "--duration", "10"]);
    let link = Link::connect(&udpout(&peer), Options::default()).expect("connect");
    link.wait_for_vehicle(Duration::from_secs(5)).expect("vehicle");
    link.arm().expect("arm");
    link.set_mode(Mode::AltHold).expect("ALT_HOLD");
    drop(link);
    let t = peer.finish();
    assert_eq!(t.commands(), vec![(400, 1, 0), (176, 1, 2), (400, 0, 0)]);
    assert_eq!(t.summary["armed"], false, "dropped while armed");
    let mcs = t.gcs("MANUAL_CONTROL");
    let disarm = t
        .gcs("COMMAND_LONG")
        .iter()
        .find(|r| r.int("command") == 400 && r.float("param1") == 0.0)
        .map(|r| r.t)
        .unwrap();
    assert!(
        mcs.iter().filter(|r| r.t <= disarm).all(|r| r.is_neutral()),
        "neutral before the disarm"
    );
}

#[test]
fn a_session_vehicle_dropped_after_arming_leaves_neutral_and_disarms() {
    use diverlink::decision_file::DecisionFile;
    use diverlink::session::{FileSource, Input, LinkVehicle, Session};
    // A control session on the real link: engaged, searching (the sticks turn), then dropped mid-run as
    // an error or a panic would drop it.
    let peer = Peer::start(&["--vehicle", "--duration", "10"]);
    let mut vehicle = LinkVehicle::new(Link::connect(&udpout(&peer), Options::default()).expect("connect"));
    vehicle
        .wait_for_vehicle(Duration::from_secs(5))
        .expect("wait")
        .expect("vehicle");
    vehicle
        .engage(Mode::AltHold, true)
        .expect("engage")
        .expect("engaged");
    let plan = DecisionFile::parse(r#"{"t": 0.0, "gesture": "NONE", "confidence": 0.9}"#, "plan").unwrap();
    let mission = Mission::new(MissionConfig::default()).unwrap();
    let mut session = Session::new(mission, Box::new(FileSource::new(plan, "plan")), vehicle);
    session.operator(Operator::Start);
    let frame = diverlink::Frame::empty(diverlink::Layout::Holistic);
    let t0 = Instant::now();
    let mut turning = false;
    for i in 0..30 {
        let step = session
            .step(f64::from(i) * 0.1, Input::Frame(&frame))
            .expect("step");
        turning |= step.sticks.is_some_and(|s| s.r != 0);
        std::thread::sleep(
            (t0 + Duration::from_millis(100 * (i as u64 + 1))).saturating_duration_since(Instant::now()),
        );
    }
    assert!(turning, "the session never searched");
    drop(session);
    let t = peer.finish();
    assert_eq!(t.summary["armed"], false, "dropped while armed");
    let mcs = t.gcs("MANUAL_CONTROL");
    assert!(mcs.iter().any(|r| r.int("r") != 0), "no turn reached the vehicle");
    let disarm = t
        .gcs("COMMAND_LONG")
        .iter()
        .find(|r| r.int("command") == 400 && r.float("param1") == 0.0)
        .map(|r| r.t)
        .expect("a disarm");
    let before: Vec<_> = mcs.iter().filter(|r| r.t <= disarm).collect();
    assert!(
        before.last().is_some_and(|r| r.is_neutral()),
        "neutral before the disarm: {before:?}"
    );
}
