//! The ArduSub link against a real pymavlink peer on loopback (`tests/peers/vehicle.py`).
//!
//! Needs `DIVERLINK_PYTHON` (set by `source .venv/diverlink.env` after `bash scripts/setup.sh`); without
//! it every test here fails with that instruction.

#[path = "peers/peer.rs"]
mod peer;

use std::time::{Duration, Instant};

use diverlink::ardusub::{Link, LinkError, Mode, Options, signing::SigningKey};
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
        wrench: [0.5, -0.2, 0.3, 0.0, 0.0, -0.4],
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

    // The motion itself: x forward, y left, z up outside the dead zone, r anticlockwise.
    let moving: Vec<_> = mcs.iter().filter(|r| !r.is_neutral()).collect();
    assert!(
        moving.len() >= 18,
        "only {} motion messages in 1.2 s at 20 Hz",
        moving.len()
    );
    for r in &moving {
        assert_eq!(
            (r.int("x"), r.int("y"), r.int("z"), r.int("r")),
            (500, -200, 825, -400),
            "{r:?}"
        );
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
    // The last heartbeat came up to 1 s before the silence, the timeout is 1 s.
    assert!(
        (0.0..=1.2).contains(&detect),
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

#[test]
fn garbage_and_foreign_messages_are_counted_and_ignored() {
    let peer = Peer::start(&["--vehicle", "--garbage", "--duration", "6"]);
    let link = Link::connect(&udpout(&peer), Options::default()).expect("connect");
    link.wait_for_vehicle(Duration::from_secs(5)).expect("vehicle");
    std::thread::sleep(Duration::from_millis(2200));
    let s = link.link_status();
    link.close();
    peer.finish();
    assert!(s.link_alive);
    // The bad-CRC frame, the undecodable frame and the foreign system all claimed "armed": none counts.
    assert!(!s.armed, "{s:?}");
    assert_eq!(s.mode, Some(Mode::Manual.number()));
    assert!(
        s.stats.malformed >= 1,
        "undecodable frame not counted: {:?}",
        s.stats
    );
    assert!(
        s.stats.ignored >= 1,
        "foreign heartbeat not counted: {:?}",
        s.stats
    );
    assert!(
        s.stats.vehicle_heartbeats >= 2 && s.stats.sys_status >= 2,
        "{:?}",
        s.stats
    );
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
