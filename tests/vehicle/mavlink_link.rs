//! The ArduSub link against a real pymavlink peer on loopback (`tests/peers/vehicle.py`).
//!
//! Needs `DIVERLINK_PYTHON` (set by `source .venv/diverlink.env` after `bash scripts/setup.sh`); without
//! it every test here fails with that instruction.
//! The link as a ground station speaks it: the stream, arming, modes and STOP as pymavlink decodes them,
//! the transports, signing, refusals, and datagrams that are not the vehicle's. What the link does about
//! the vehicle's own state and silence is `mavlink_vehicle`.

use crate::peer;

use std::time::{Duration, Instant};

use crate::link_common::{assert_well_formed, hold, udpout};
use diverlink::ardusub::{Link, LinkError, LinkStatus, Mode, Options, signing::SigningKey};
use diverlink::fsm::Command;
use peer::{Peer, free_udp_port, median_gap, unix_now};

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
    peer::assert_stopped_after(&mcs, stop_at, 0.050 + 0.015);

    // The commands, in order: arm, ALT_HOLD, disarm.
    assert_eq!(t.commands(), vec![(400, 1, 0), (176, 1, 2), (400, 0, 0)]);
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
