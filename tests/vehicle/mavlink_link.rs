//! The ArduSub link against a real pymavlink peer on loopback (`tests/peers/vehicle.py`).
//!
//! Needs `DIVERLINK_PYTHON` (set by `source .venv/diverlink.env` after `bash scripts/setup.sh`); without
//! it every test here fails with that instruction.

use crate::peer;

use std::time::{Duration, Instant};

use diverlink::ardusub::{
    Link, LinkError, LinkStatus, Mode, Options, Override, ThrottleParams, signing::SigningKey,
};
use diverlink::fsm::{Command, Event, Gesture, Mission, MissionConfig, Operator};
use peer::{Peer, Transcript, free_udp_port, median_gap, unix_now};

fn udpout(peer: &Peer) -> String {
    format!("udpout:127.0.0.1:{}", peer.port)
}

/// Every MANUAL_CONTROL in range, addressed to vehicle 1 with no buttons pressed.
fn assert_well_formed(t: &Transcript) {
    for r in t.gcs("MANUAL_CONTROL") {
        for axis in ["x", "y", "r"] {
            assert!(
                (-1000..=1000).contains(&r.int(axis)),
                "{axis} out of range: {r:?}"
            );
        }
        assert!((0..=1000).contains(&r.int("z")), "z out of range: {r:?}");
        assert_eq!(r.int("target"), 1, "{r:?}");
        assert_eq!(r.int("buttons"), 0, "{r:?}");
        assert_eq!(r.src_component, 190, "{r:?}");
    }
}

/// Drive `link` with `c` for `d`, refreshing it faster than the command timeout.
fn hold(link: &Link, c: Command, d: Duration) {
    let end = Instant::now() + d;
    while Instant::now() < end {
        link.set_command(c);
        std::thread::sleep(Duration::from_millis(40));
    }
}

#[test]
fn gcs_stream_arm_mode_and_stop_as_pymavlink_decodes_them() {
    let peer = Peer::start(&["--vehicle", "--duration", "8"]);
    let opts = Options {
        control_hz: 20.0,
        ..Options::default()
    };
    let link = Link::connect(&udpout(&peer), opts).expect("connect");
    let status = link
        .wait_for_vehicle(Duration::from_secs(5))
        .expect("vehicle heartbeat");
    assert!(!status.armed);
    assert_eq!(status.mode, Some(Mode::Manual.number()));

    link.arm().expect("arm");
    link.set_mode(Mode::AltHold).expect("ALT_HOLD");
    let s = link.status();
    assert!(s.armed && s.link_alive);
    assert_eq!(s.mode, Some(2));

    hold(&link, Command::Hold, Duration::from_millis(600));
    let motion = Command::Wrench {
        wrench: [0.5, -0.2, 0.33, 0.0, 0.0, -0.4],
    };
    hold(&link, motion, Duration::from_millis(1200));
    let stop_at = unix_now();
    link.set_command(Command::Neutral);
    hold(&link, Command::Neutral, Duration::from_millis(700));
    link.disarm().expect("disarm");
    assert!(!link.status().armed);
    let stats = link.stats();
    link.close();
    let t = peer.finish();
    assert_well_formed(&t);

    // HEARTBEAT as a GCS at 1 Hz.
    let hbs = t.gcs("HEARTBEAT");
    assert!(hbs.len() >= 3, "only {} GCS heartbeats", hbs.len());
    for h in &hbs {
        assert_eq!(h.int("type"), 6, "MAV_TYPE_GCS: {h:?}");
        assert_eq!(h.int("autopilot"), 8, "MAV_AUTOPILOT_INVALID: {h:?}");
    }
    let hb_gap = median_gap(&hbs.iter().map(|r| r.t).collect::<Vec<_>>());
    assert!((0.85..=1.15).contains(&hb_gap), "heartbeat period {hb_gap:.3} s");

    // MANUAL_CONTROL at the configured 20 Hz.
    let mcs = t.gcs("MANUAL_CONTROL");
    let times: Vec<f64> = mcs.iter().map(|r| r.t).collect();
    let gap = median_gap(&times);
    assert!(
        (0.045..=0.055).contains(&gap),
        "MANUAL_CONTROL median period {gap:.4} s, want 0.050"
    );
    let span = times.last().unwrap() - times.first().unwrap();
    let rate = (times.len() - 1) as f64 / span;
    assert!(
        (18.0..=21.0).contains(&rate),
        "MANUAL_CONTROL rate {rate:.2} Hz over {span:.2} s"
    );
    // Every message sent was decoded: those counted, plus the final neutral of close() (and at most one
    // tick that fell between the snapshot and close).
    let sent = stats.manual_control_sent as usize;
    assert!(
        (sent + 1..=sent + 2).contains(&mcs.len()),
        "sent {sent}, decoded {}",
        mcs.len()
    );

    // The motion itself: x forward, y left, z up outside the dead zone, r anticlockwise. At ArduSub's
    // default parameters (what the peer answers) a full stick climbs 190.5 cm/s; 0.33 of it is 62.9 cm/s,
    // which needs control_in 633 (PWM 1618): z 795 climbs 63.1 cm/s, z 794 only 62.4.
    let moving: Vec<_> = mcs.iter().filter(|r| !r.is_neutral()).collect();
    assert!(
        moving.len() >= 18,
        "only {} motion messages in 1.2 s at 20 Hz",
        moving.len()
    );
    for r in &moving {
        assert_eq!(
            (r.int("x"), r.int("y"), r.int("z"), r.int("r")),
            (500, -200, 795, -400),
            "{r:?}"
        );
        let climb = r.climb.expect("the peer's climb rate");
        assert!((62.86..63.2).contains(&climb), "{climb} cm/s");
    }
    // Neutral (z = 500) before the motion, and within one control period of STOP.
    assert!(
        mcs.iter()
            .take_while(|r| r.t < moving[0].t)
            .all(|r| r.is_neutral())
    );
    let first_neutral = mcs
        .iter()
        .find(|r| r.t > stop_at && r.is_neutral())
        .expect("neutral after STOP");
    let last_motion = moving.last().unwrap();
    assert!(
        first_neutral.t - stop_at <= 0.050 + 0.015,
        "neutral {:.3} s after STOP",
        first_neutral.t - stop_at
    );
    assert!(
        last_motion.t < first_neutral.t && last_motion.t - stop_at <= 0.015,
        "motion after STOP"
    );
    assert!(
        mcs.iter()
            .filter(|r| r.t > first_neutral.t)
            .all(|r| r.is_neutral())
    );

    // The commands, in order: arm, ALT_HOLD, disarm.
    assert_eq!(t.commands(), vec![(400, 1, 0), (176, 1, 2), (400, 0, 0)]);
}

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
    let mut mission = Mission::new(MissionConfig::default()).expect("default mission");
    let t0 = Instant::now();
    let mut lost_at = None;
    let mut states = Vec::new();
    while t0.elapsed() < Duration::from_secs(5) {
        let now = t0.elapsed().as_secs_f64();
        mission.handle(&Event::Tick { now });
        mission.handle(&Event::Vehicle(link.status()));
        mission.handle(&Event::Decision {
            gesture: Gesture::None,
            confidence: 0.9,
            fired: None,
        });
        if states.is_empty() {
            mission.handle(&Event::Operator(Operator::Start));
        }
        let name = mission.state_name();
        if states.last() != Some(&name) {
            states.push(name);
        }
        link.set_command(mission.command());
        if lost_at.is_none() && !link.status().link_alive {
            lost_at = Some(unix_now());
        }
        std::thread::sleep(Duration::from_millis(30));
    }
    let final_command = mission.command();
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

/// Poll `link` until `ready` holds (or `within` passes), then return the status it holds on.
fn status_once(link: &Link, within: Duration, ready: impl Fn(&LinkStatus) -> bool) -> LinkStatus {
    let end = Instant::now() + within;
    loop {
        let s = link.link_status();
        if ready(&s) || Instant::now() >= end {
            return s;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn garbage_and_foreign_messages_are_counted_and_ignored() {
    // After every genuine HEARTBEAT (disarmed, MANUAL) the peer sends six lies, all claiming armed and
    // ALT_HOLD: noise, a bad checksum, an undecodable enum, another system, a camera of the vehicle, a GCS
    // posing as the autopilot. The last word the link hears is always a lie, so any lie it believed would
    // show in the final state; and each kind is counted exactly.
    let peer = Peer::start(&["--vehicle", "--garbage", "--duration", "6"]);
    let link = Link::connect(&udpout(&peer), Options::default()).expect("connect");
    link.wait_for_vehicle(Duration::from_secs(5)).expect("vehicle");
    std::thread::sleep(Duration::from_millis(2200));
    let t = peer.finish();
    let n = t.summary_int("heartbeats_sent") as u64;
    // Wait for the last burst to be read, however it is judged.
    let s = status_once(&link, Duration::from_secs(2), |s| {
        s.stats.malformed + s.stats.ignored + s.stats.vehicle_heartbeats >= 7 * n
    });
    link.close();
    assert!(n >= 3, "{n} heartbeats");
    assert!(!s.armed, "a lie was believed: {s:?}");
    assert_eq!(s.mode, Some(Mode::Manual.number()), "{s:?}");
    assert_eq!(s.stats.vehicle_heartbeats, n, "{:?}", s.stats);
    assert_eq!(s.stats.sys_status, n, "{:?}", s.stats);
    // Noise and the bad checksum are datagrams with no frame; the bad enum a frame that does not decode.
    assert_eq!(s.stats.malformed, 3 * n, "{:?}", s.stats);
    // Another system, a camera, a GCS.
    assert_eq!(s.stats.ignored, 3 * n, "{:?}", s.stats);
    let battery = s.battery.expect("SYS_STATUS battery");
    assert_eq!(battery.voltage_v, Some(15.8));
    assert_eq!(battery.current_a, Some(1.2));
    assert_eq!(battery.remaining_pct, Some(87));
}

#[test]
fn refusals_and_unconfirmed_modes_are_clear_errors() {
    let peer = Peer::start(&["--vehicle", "--deny-arm", "--ignore-mode", "--duration", "8"]);
    let opts = Options {
        confirm_timeout: Duration::from_millis(1500),
        ..Options::default()
    };
    let link = Link::connect(&udpout(&peer), opts).expect("connect");
    link.wait_for_vehicle(Duration::from_secs(5)).expect("vehicle");
    let err = link.arm().expect_err("arm was denied");
    assert!(matches!(err, LinkError::Rejected { .. }), "{err}");
    assert!(
        err.to_string().contains("MAV_RESULT_DENIED") && err.to_string().contains("arm"),
        "{err}"
    );
    let t0 = Instant::now();
    let err = link.set_mode(Mode::AltHold).expect_err("mode never shows");
    let waited = t0.elapsed();
    let msg = err.to_string();
    assert!(matches!(err, LinkError::Timeout { .. }), "{msg}");
    assert!(
        msg.contains("ALT_HOLD") && msg.contains("accepted") && msg.contains("MANUAL (19)"),
        "{msg}"
    );
    assert!(
        waited >= Duration::from_millis(1400) && waited < Duration::from_millis(2500),
        "{waited:?}"
    );
    link.close();
    let t = peer.finish();
    // Unconfirmed, the mode command was repeated (once a second) with a rising confirmation count.
    let modes: Vec<i64> = t
        .gcs("COMMAND_LONG")
        .iter()
        .filter(|r| r.int("command") == 176)
        .map(|r| r.int("confirmation"))
        .collect();
    assert_eq!(modes, vec![0, 1], "{modes:?}");
}

#[test]
fn a_listener_that_is_not_a_vehicle_gets_neutral_and_no_vehicle_is_an_error() {
    let peer = Peer::start(&["--duration", "5"]);
    let link = Link::connect(&udpout(&peer), Options::default()).expect("connect");
    link.set_command(Command::Wrench {
        wrench: [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    });
    let err = link
        .wait_for_vehicle(Duration::from_millis(1200))
        .expect_err("no vehicle");
    assert!(matches!(err, LinkError::NoVehicle { system: 1, .. }), "{err}");
    let err = link.arm().expect_err("cannot arm without a vehicle");
    assert!(matches!(err, LinkError::NoVehicle { .. }), "{err}");
    link.close();
    let t = peer.finish();
    let mcs = t.gcs("MANUAL_CONTROL");
    assert!(mcs.len() >= 8, "{}", mcs.len());
    assert!(
        mcs.iter().all(|r| r.is_neutral()),
        "motion sent to a vehicle never seen"
    );
    assert!(t.gcs("HEARTBEAT").len() >= 2);
    assert!(
        t.gcs("COMMAND_LONG").is_empty(),
        "a command went out with no vehicle"
    );
}

#[test]
fn udpin_answers_the_vehicle_that_spoke_first() {
    let port = free_udp_port();
    let link = Link::connect(&format!("udpin:127.0.0.1:{port}"), Options::default()).expect("udpin");
    let p = port.to_string();
    let peer = Peer::start(&[
        "--vehicle",
        "--transport",
        "udpout",
        "--connect",
        &p,
        "--duration",
        "6",
    ]);
    link.wait_for_vehicle(Duration::from_secs(5))
        .expect("vehicle heartbeat on udpin");
    link.arm().expect("arm over udpin");
    hold(&link, Command::Hold, Duration::from_millis(500));
    link.close();
    let t = peer.finish();
    assert!(t.gcs("MANUAL_CONTROL").len() >= 4);
    assert!(t.gcs("COMMAND_LONG").iter().any(|r| r.int("command") == 400));
}

#[test]
fn tcpout_reaches_a_tcp_vehicle() {
    let peer = Peer::start(&["--vehicle", "--transport", "tcpin", "--duration", "6"]);
    let link = Link::connect(&format!("tcpout:127.0.0.1:{}", peer.port), Options::default()).expect("tcpout");
    link.wait_for_vehicle(Duration::from_secs(5))
        .expect("vehicle heartbeat over TCP");
    link.set_mode(Mode::AltHold).expect("ALT_HOLD over TCP");
    hold(&link, Command::Hold, Duration::from_millis(500));
    link.close();
    let t = peer.finish();
    assert!(t.gcs("MANUAL_CONTROL").len() >= 4);
    assert!(t.gcs("MANUAL_CONTROL").iter().all(|r| r.is_neutral()));
}

fn key_file(dir: &tempfile::TempDir, key: &SigningKey) -> std::path::PathBuf {
    let path = dir.path().join("mavlink.key");
    std::fs::write(&path, key.to_hex()).expect("write key");
    path
}

#[test]
fn signed_link_with_the_vehicle_key_and_refusal_of_a_wrong_key() {
    let dir = tempfile::tempdir().expect("tmp");
    let key = SigningKey::from_bytes(*b"diverlink-test-signing-key-32byt").expect("key");
    let peer = Peer::start(&["--vehicle", "--signing-key", &key.to_hex(), "--duration", "6"]);
    let opts = Options {
        signing_key: Some(key_file(&dir, &key)),
        ..Options::default()
    };
    let link = Link::connect(&udpout(&peer), opts).expect("connect");
    link.wait_for_vehicle(Duration::from_secs(5))
        .expect("signed vehicle heartbeat");
    link.arm().expect("signed arm accepted by the vehicle");
    hold(&link, Command::Hold, Duration::from_millis(400));
    link.close();
    let t = peer.finish();
    let ours: Vec<_> = t.records.iter().filter(|r| r.src_system == 255).collect();
    assert!(ours.len() >= 5);
    assert!(
        ours.iter().all(|r| r.signed),
        "an unsigned message reached the signing vehicle"
    );

    // A GCS with another key hears nothing it trusts, and the vehicle decodes nothing from it.
    let other = SigningKey::from_bytes(*b"not-the-key-the-vehicle-holds-32").expect("key");
    let dir2 = tempfile::tempdir().expect("tmp");
    let peer = Peer::start(&["--vehicle", "--signing-key", &key.to_hex(), "--duration", "5"]);
    let opts = Options {
        signing_key: Some(key_file(&dir2, &other)),
        ..Options::default()
    };
    let link = Link::connect(&udpout(&peer), opts).expect("connect");
    let err = link
        .wait_for_vehicle(Duration::from_millis(2500))
        .expect_err("wrong key");
    assert!(matches!(err, LinkError::NoVehicle { .. }), "{err}");
    link.close();
    let t = peer.finish();
    assert!(
        t.records.iter().all(|r| r.src_system != 255),
        "the vehicle accepted a wrong signature"
    );
}

// ---- the vehicle's own state (issue #10 item 5) ----

/// Drive `link` with `motion` for `d` while a mission watches `link.status()`; returns the mission's states
/// in order.
fn drive_and_watch(link: &Link, motion: Command, d: Duration) -> Vec<&'static str> {
    let mut mission = Mission::new(MissionConfig::default()).expect("default mission");
    let t0 = Instant::now();
    let mut states: Vec<&'static str> = Vec::new();
    while t0.elapsed() < d {
        mission.handle(&Event::Tick {
            now: t0.elapsed().as_secs_f64(),
        });
        mission.handle(&Event::Vehicle(link.status()));
        mission.handle(&Event::Decision {
            gesture: Gesture::None,
            confidence: 0.9,
            fired: None,
        });
        if states.is_empty() {
            mission.handle(&Event::Operator(Operator::Start));
        }
        let name = mission.state_name();
        if states.last() != Some(&name) {
            states.push(name);
        }
        // The caller keeps asking for motion: the link alone must stop it.
        link.set_command(motion);
        std::thread::sleep(Duration::from_millis(20));
    }
    states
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

#[test]
fn a_vehicle_that_leaves_alt_hold_gets_only_neutral_and_no_mode_requests() {
    // ArduSub drops to MANUAL on a depth-sensor failure; the peer does it 1 s after ALT_HOLD.
    let peer = Peer::start(&["--vehicle", "--switch-mode-after", "1.0", "--duration", "12"]);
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
    let t = peer.finish();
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
    let t = peer.finish();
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

// ---- the link (item 9) ----

fn spoofed_datagrams_cannot_take_a_udpin_link(signing: bool) {
    let dir = tempfile::tempdir().expect("tmp");
    let key = SigningKey::from_bytes(*b"diverlink-test-signing-key-32byt").expect("key");
    let port = free_udp_port();
    let opts = Options {
        control_hz: 20.0,
        signing_key: signing.then(|| key_file(&dir, &key)),
        ..Options::default()
    };
    let link = Link::connect(&format!("udpin:127.0.0.1:{port}"), opts).expect("udpin");
    let p = port.to_string();
    let hex = key.to_hex();
    let mut args = vec![
        "--vehicle",
        "--transport",
        "udpout",
        "--connect",
        &p,
        "--spoof",
        "--duration",
        "10",
    ];
    if signing {
        // Signing on: the spoofer's (unsigned) vehicle heartbeats come first, before the vehicle's own.
        args.extend(["--signing-key", &hex, "--spoof-early"]);
    }
    let peer = Peer::start(&args);
    link.wait_for_vehicle(Duration::from_secs(5))
        .expect("vehicle heartbeat on udpin");
    // The spoofer claims an armed vehicle in ALT_HOLD five times a second; the vehicle is disarmed, in
    // MANUAL. Watch every state the link reports.
    let end = Instant::now() + Duration::from_millis(2500);
    let mut peers = std::collections::BTreeSet::new();
    while Instant::now() < end {
        let s = link.link_status();
        assert!(!s.armed, "a spoofed heartbeat was believed: {s:?}");
        assert_eq!(s.mode, Some(19), "{s:?}");
        peers.insert(s.peer);
        link.set_command(Command::Hold);
        std::thread::sleep(Duration::from_millis(20));
    }
    // The spoofer also sends DENIED acks for arming, addressed to us: they come from the wrong address.
    link.arm().expect("arm, spoofed refusals notwithstanding");
    let stats = link.stats();
    link.close();
    let t = peer.finish();
    assert_eq!(peers.len(), 1, "the reply address moved: {peers:?}");
    let locked = peers.into_iter().next().flatten().expect("locked on");
    assert_eq!(i64::from(locked.port()), t.summary_int("own_port"));
    assert!(t.summary_int("side_sent") >= 10, "{}", t.summary);
    assert_eq!(
        t.summary_int("side_received"),
        0,
        "the spoofer received our stream"
    );
    assert!(t.gcs("MANUAL_CONTROL").len() >= 40);
    assert!(t.gcs("COMMAND_LONG").iter().any(|r| r.int("command") == 400));
    if signing {
        assert!(stats.foreign_source + stats.bad_signature >= 10, "{stats:?}");
    } else {
        assert!(stats.foreign_source >= 10, "{stats:?}");
    }
}

#[test]
fn spoofed_datagrams_cannot_redirect_a_udpin_link() {
    spoofed_datagrams_cannot_take_a_udpin_link(false);
}

#[test]
fn with_signing_unsigned_spoofs_cannot_even_lock_a_udpin_link() {
    spoofed_datagrams_cannot_take_a_udpin_link(true);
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
fn acks_for_other_targets_or_components_decide_nothing() {
    // Before each real ACCEPTED ack: a DENIED one addressed to another GCS (system 77), and a DENIED one
    // for us from a camera (component 100).
    let peer = Peer::start(&["--vehicle", "--foreign-acks", "--duration", "8"]);
    let link = Link::connect(&udpout(&peer), Options::default()).expect("connect");
    link.wait_for_vehicle(Duration::from_secs(5)).expect("vehicle");
    link.arm().expect("arm: the refusals were not for us");
    link.set_mode(Mode::AltHold).expect("ALT_HOLD");
    let s = link.stats();
    link.close();
    peer.finish();
    assert!(s.not_for_us >= 2, "{s:?}");
    assert!(s.command_acks >= 2, "{s:?}");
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
