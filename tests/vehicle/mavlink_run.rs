//! `diverlink run` end to end against a pymavlink vehicle on loopback (`tests/peers/vehicle.py`), with
//! scripted decisions (`--decisions`) standing in for the engine; `mavlink_run_engine` runs the real one,
//! `mavlink_signals` stops a run from outside.
//!
//! Needs `DIVERLINK_PYTHON` (`source .venv/diverlink.env` after `bash scripts/setup.sh`).

use crate::peer;
use crate::run_common;

use std::time::Duration;

use diverlink::ardusub::ControlMap;
use diverlink::ardusub::manual_control::for_command;
use peer::{Peer, Record, Transcript, median_gap};
use run_common::{assert_in_range, confirmed, decisions, logged_sticks, read_log, recording, run, text};

/// The z the link sends for a pure heave at ArduSub's default throttle parameters (what the peer
/// answers): the library's own throttle model, whose numbers are checked in src/ardusub/heave.rs.
fn heave_z(heave: f64) -> i16 {
    let c = diverlink::fsm::Command::Wrench {
        wrench: [0.0, 0.0, heave, 0.0, 0.0, 0.0],
    };
    let z = for_command(&c, &ControlMap::default()).z;
    assert!(
        if heave > 0.0 { z > 500 } else { z < 500 },
        "heave {heave}: z {z}"
    );
    z
}

/// What a MANUAL_CONTROL does, in words, for comparing sequences.
fn phase(r: &Record) -> &'static str {
    match (r.int("x"), r.int("y"), r.int("z"), r.int("r")) {
        (0, 0, 500, 0) => "neutral",
        (0, 0, 500, r) if r > 0 => "yaw right",
        (0, 0, z, 0) if z > 500 => "up",
        (0, 0, z, 0) if z < 500 => "down",
        _ => "other",
    }
}

fn phases(t: &Transcript) -> Vec<&'static str> {
    let mut out: Vec<&'static str> = t.gcs("MANUAL_CONTROL").iter().map(|r| phase(r)).collect();
    out.dedup();
    out
}

#[test]
fn scripted_gestures_reach_the_vehicle_as_the_expected_commands() {
    let dir = tempfile::tempdir().expect("tmp");
    let source = recording(
        dir.path(),
        6.0,
        Some(1.0),
        "60,75,ASCEND\n75,90,OKAY\n135,150,STOP\n",
    );
    let plan = decisions(
        dir.path(),
        &[
            r#"{"t": 0.0, "gesture": "NONE", "confidence": 0.9}"#,
            r#"{"t": 2.0, "gesture": "ASCEND", "confidence": 0.9}"#,
            r#"{"t": 2.5, "gesture": "OKAY", "confidence": 0.9}"#,
            r#"{"t": 3.0, "gesture": "NONE", "confidence": 0.9}"#,
            r#"{"t": 4.5, "gesture": "STOP", "confidence": 0.95}"#,
            r#"{"t": 5.0, "gesture": "NONE", "confidence": 0.9}"#,
        ],
    );
    let log = dir.path().join("run.jsonl");
    let peer = Peer::start(&["--vehicle", "--duration", "30"]);
    let addr = format!("udpout:127.0.0.1:{}", peer.port);
    let out = run(
        &[
            "--source",
            source.to_str().unwrap(),
            "--decisions",
            plan.to_str().unwrap(),
            "--mavlink",
            &addr,
            "--speed",
            "2",
            "--control-hz",
            "20",
            "--linger",
            "0.5",
            "--log",
            log.to_str().unwrap(),
        ],
        Duration::from_secs(25),
    );
    let t = peer.finish();
    assert!(out.status.success(), "{}", text(&out));
    assert_in_range(&t);

    // Arm, ALT_HOLD, then disarm at the end.
    assert_eq!(t.commands(), vec![(400, 1, 0), (176, 1, 2), (400, 0, 0)]);
    // Search turns right in place, Approach/Engaged hold (diver centred at the target size), ASCEND
    // confirmed by OKAY rises outside the ALT_HOLD dead zone, STOP holds.
    assert_eq!(
        phases(&t),
        vec!["neutral", "yaw right", "neutral", "up", "neutral"],
        "{:?}",
        phases(&t)
    );
    let mcs = t.gcs("MANUAL_CONTROL");
    let top = mcs.iter().map(|r| r.int("z")).max().unwrap();
    assert_eq!(
        top,
        i64::from(heave_z(0.4)),
        "0.4 ascent at ArduSub's default parameters (docs/ardusub.md, heave)"
    );
    assert!(
        mcs.iter().any(|r| r.int("r") == 150),
        "search yaw 0.15 -> r = 150"
    );
    let gap = median_gap(&mcs.iter().map(|r| r.t).collect::<Vec<_>>());
    assert!((0.045..=0.055).contains(&gap), "MANUAL_CONTROL period {gap}");
    let hb = median_gap(&t.gcs("HEARTBEAT").iter().map(|r| r.t).collect::<Vec<_>>());
    assert!((0.85..=1.15).contains(&hb), "HEARTBEAT period {hb}");

    // The log: decisions, transitions and commands, in order, with a STOP that went out within one
    // control period (50 ms; 20 ms slack for scheduling).
    let entries = read_log(&log);
    let kinds: Vec<&str> = entries.iter().filter_map(|e| e["kind"].as_str()).collect();
    assert_eq!(kinds.first(), Some(&"vehicle"));
    assert_eq!(kinds.last(), Some(&"end"));
    assert!(
        kinds.contains(&"start") && kinds.contains(&"transition"),
        "{kinds:?}"
    );
    let decided: Vec<&str> = entries
        .iter()
        .filter(|e| e["kind"] == "decision")
        .filter_map(|e| e["gesture"].as_str())
        .collect();
    assert_eq!(decided, vec!["NONE", "ASCEND", "OKAY", "NONE", "STOP", "NONE"]);
    let to: Vec<&str> = entries
        .iter()
        .filter(|e| e["kind"] == "transition")
        .filter_map(|e| e["to"].as_str())
        .collect();
    for s in [
        "Search",
        "Approach",
        "Engaged.Awaiting",
        "Engaged.Confirming",
        "Engaged.Executing",
        "Stopped",
    ] {
        assert!(to.contains(&s), "no transition to {s}: {to:?}");
    }
    let stop = entries
        .iter()
        .find(|e| e["kind"] == "command" && e["state"] == "Stopped")
        .expect("a command logged in Stopped");
    let stop_wall = stop["wall"].as_f64().unwrap();
    assert_eq!(stop["sticks"]["z"], 500);
    peer::assert_stopped_after(&mcs, stop_wall, 0.070);
    // Every stick value pymavlink decoded is one the log says was commanded.
    let logged = logged_sticks(&entries);
    for r in &mcs {
        let v = r.sticks();
        assert!(
            r.is_neutral() || logged.contains(&v),
            "{v:?} sent but never logged"
        );
    }
    let end = entries.last().unwrap();
    assert_eq!(end["reason"], "finished");
    assert!(end["link"]["manual_control_sent"].as_u64().unwrap() >= 60);
}

#[test]
fn a_vehicle_that_falls_silent_sends_the_mission_to_failsafe_and_the_link_to_neutral() {
    let dir = tempfile::tempdir().expect("tmp");
    let source = recording(dir.path(), 6.0, None, "");
    let plan = decisions(
        dir.path(),
        &[r#"{"t": 0.0, "gesture": "NONE", "confidence": 0.9}"#],
    );
    let log = dir.path().join("run.jsonl");
    let peer = Peer::start(&["--vehicle", "--silent-after", "2.0", "--duration", "30"]);
    let addr = format!("udpout:127.0.0.1:{}", peer.port);
    let out = run(
        &[
            "--source",
            source.to_str().unwrap(),
            "--decisions",
            plan.to_str().unwrap(),
            "--mavlink",
            &addr,
            "--vehicle-timeout",
            "1",
            "--linger",
            "0",
            "--log",
            log.to_str().unwrap(),
        ],
        Duration::from_secs(25),
    );
    let t = peer.finish();
    // Disarming a vehicle that is gone fails, and the run says so.
    assert!(!out.status.success(), "{}", text(&out));
    assert!(text(&out).contains("disarm"), "{}", text(&out));
    assert_in_range(&t);
    let silent = t.silent_from.expect("peer went silent");

    let entries = read_log(&log);
    let failsafe = entries
        .iter()
        .find(|e| e["kind"] == "transition" && e["to"] == "Failsafe")
        .unwrap_or_else(|| panic!("no Failsafe transition in {entries:?}"));
    let at = failsafe["wall"].as_f64().unwrap();
    assert!(
        at - silent <= 1.0 + 0.3,
        "Failsafe {:.2} s after the vehicle fell silent",
        at - silent
    );
    let lost = entries
        .iter()
        .find(|e| e["kind"] == "vehicle" && e["link_alive"] == false)
        .expect("logged loss");
    assert!(lost["wall"].as_f64().unwrap() <= at + 0.05);
    assert_eq!(entries.last().unwrap()["state"], "Failsafe");

    let mcs = t.gcs("MANUAL_CONTROL");
    assert!(
        mcs.iter().any(|r| r.t < silent && r.int("r") > 0),
        "Search yawed before the silence"
    );
    let after: Vec<_> = mcs.iter().filter(|r| r.t > at + 0.11).collect();
    assert!(
        after.len() >= 20,
        "the link must keep sending after link loss: {}",
        after.len()
    );
    assert!(after.iter().all(|r| r.is_neutral()), "motion after link loss");
}

#[test]
fn dry_run_prints_the_commands_and_opens_no_link() {
    let dir = tempfile::tempdir().expect("tmp");
    let source = recording(dir.path(), 6.0, Some(1.0), "");
    let plan = confirmed(dir.path(), "DESCEND");
    let out = run(
        &[
            "--source",
            source.to_str().unwrap(),
            "--decisions",
            plan.to_str().unwrap(),
            "--dry-run",
            "--speed",
            "20",
        ],
        Duration::from_secs(20),
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", text(&out));
    assert!(stdout.contains("Search") && stdout.contains("r=150"), "{stdout}");
    assert!(
        stdout.contains("Engaged.Executing") && stdout.contains(&format!("z={}", heave_z(-0.4))),
        "descent 0.4 -> z = {} at ArduSub's default parameters: {stdout}",
        heave_z(-0.4)
    );
    assert!(stdout.contains("disarm (dry run)"), "{stdout}");
}

#[test]
fn bad_inputs_are_clear_errors() {
    let dir = tempfile::tempdir().expect("tmp");
    let source = recording(dir.path(), 1.0, None, "");
    let bad_plan = decisions(dir.path(), &[r#"{"t": 0.0, "gesture": "WAVE"}"#]);
    let out = run(
        &[
            "--source",
            source.to_str().unwrap(),
            "--decisions",
            bad_plan.to_str().unwrap(),
            "--dry-run",
        ],
        Duration::from_secs(10),
    );
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("decisions.jsonl line 1") && err.contains("WAVE") && err.contains("BUDDY_UP"),
        "{err}"
    );

    let out = run(&["--source", "no/such.npy", "--dry-run"], Duration::from_secs(10));
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("no/such.npy"),
        "{}",
        text(&out)
    );

    let plan = decisions(dir.path(), &[r#"{"t": 0.0, "gesture": "NONE"}"#]);
    let out = run(
        &[
            "--source",
            source.to_str().unwrap(),
            "--decisions",
            plan.to_str().unwrap(),
            "--mavlink",
            "udp:1.2.3.4",
        ],
        Duration::from_secs(10),
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("bad MAVLink address"),
        "{}",
        text(&out)
    );
}
