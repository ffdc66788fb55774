//! `diverlink run` end to end against a pymavlink vehicle on loopback (`tests/peers/vehicle.py`), with
//! scripted decisions (`--decisions`) standing in for the engine; `mavlink_run_engine` runs the real one.
//!
//! Needs `DIVERLINK_PYTHON` (`source .venv/diverlink.env` after `bash scripts/setup.sh`).

#[path = "peers/peer.rs"]
mod peer;
mod run_common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use diverlink::keypoints::{Frame, Layout, Part};
use diverlink::sdg11::write_array_npy;
use peer::{Peer, Record, Transcript, median_gap};
use run_common::{FPS, assert_in_range, bin, logged_sticks, read_log, run, text};

/// A diver whose pose fills the box [0.35, 0.65]²: centred, size 0.30 (the mission's follow target), so
/// the box controller asks for no motion and Approach hands over to Engaged at once.
fn diver_frame() -> Frame {
    let mut f = Frame::empty(Layout::Holistic);
    let pose: Vec<f32> = (0..33)
        .flat_map(|i| {
            let x = if i % 2 == 0 { 0.35 } else { 0.65 };
            let y = if (i / 2) % 2 == 0 { 0.35 } else { 0.65 };
            [x, y, 0.0]
        })
        .collect();
    f.set_part(Part::Pose, &pose);
    f
}

/// A recording of `secs` seconds at 30 fps with the diver in view from `diver_from` seconds on (never
/// when `None`), with a ground-truth CSV beside it.
fn recording(dir: &Path, secs: f64, diver_from: Option<f64>, csv: &str) -> PathBuf {
    let streams = dir.join("streams");
    std::fs::create_dir_all(&streams).expect("mkdir");
    let n = (secs * FPS).round() as usize;
    let frames: Vec<Frame> = (0..n)
        .map(|i| match diver_from {
            Some(t0) if i as f64 / FPS >= t0 => diver_frame(),
            _ => Frame::empty(Layout::Holistic),
        })
        .collect();
    let npy = streams.join("scripted.npy");
    write_array_npy(&npy, &frames).expect("write recording");
    std::fs::write(
        npy.with_extension("csv"),
        format!("start_frame,end_frame,label\n{csv}"),
    )
    .expect("csv");
    npy
}

fn decisions(dir: &Path, lines: &[&str]) -> PathBuf {
    let p = dir.join("decisions.jsonl");
    std::fs::write(&p, lines.join("\n") + "\n").expect("write decisions");
    p
}

/// What a MANUAL_CONTROL does, in words, for comparing sequences.
fn phase(r: &Record) -> &'static str {
    match (r.int("x"), r.int("y"), r.int("z"), r.int("r")) {
        (0, 0, 500, 0) => "neutral",
        (0, 0, 500, r) if r > 0 => "yaw right",
        (0, 0, z, 0) if z > 750 => "up",
        (0, 0, z, 0) if z < 250 => "down",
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
    assert_eq!(top, 850, "0.4 ascent maps to 500 + 250 + 0.4 * 250");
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
    let first_neutral = mcs
        .iter()
        .find(|r| r.t >= stop_wall && r.is_neutral())
        .expect("neutral after STOP");
    assert!(
        first_neutral.t - stop_wall <= 0.070,
        "neutral {:.3} s after STOP",
        first_neutral.t - stop_wall
    );
    assert!(
        mcs.iter()
            .filter(|r| r.t > stop_wall + 0.01)
            .all(|r| r.is_neutral()),
        "motion after STOP"
    );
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
    let plan = decisions(
        dir.path(),
        &[
            r#"{"t": 0.0, "gesture": "NONE", "confidence": 0.9}"#,
            r#"{"t": 2.0, "gesture": "DESCEND", "confidence": 0.9}"#,
            r#"{"t": 2.5, "gesture": "OKAY", "confidence": 0.9}"#,
            r#"{"t": 3.0, "gesture": "NONE", "confidence": 0.9}"#,
        ],
    );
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
        stdout.contains("Engaged.Executing") && stdout.contains("z=150"),
        "descent 0.4 -> z = 150: {stdout}"
    );
    assert!(stdout.contains("disarm (dry run)"), "{stdout}");
}

#[test]
fn ctrl_c_stops_neutral_and_disarms() {
    let dir = tempfile::tempdir().expect("tmp");
    let source = recording(dir.path(), 20.0, None, "");
    let plan = decisions(
        dir.path(),
        &[r#"{"t": 0.0, "gesture": "NONE", "confidence": 0.9}"#],
    );
    let peer = Peer::start(&["--vehicle", "--duration", "30"]);
    let addr = format!("udpout:127.0.0.1:{}", peer.port);
    let mut child = Command::new(bin())
        .args([
            "run",
            "--source",
            source.to_str().unwrap(),
            "--decisions",
            plan.to_str().unwrap(),
        ])
        .args(["--mavlink", &addr])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start diverlink");
    std::thread::sleep(Duration::from_millis(3000));
    let sent_int = peer::unix_now();
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .expect("kill -INT");
    assert!(kill.success());
    let end = Instant::now() + Duration::from_secs(10);
    while child.try_wait().expect("wait").is_none() {
        assert!(Instant::now() < end, "diverlink run ignored Ctrl-C");
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = child.wait_with_output().expect("output");
    let t = peer.finish();
    assert_eq!(out.status.code(), Some(130), "{}", text(&out));
    assert_eq!(
        t.commands(),
        vec![(400, 1, 0), (176, 1, 2), (400, 0, 0)],
        "disarmed on Ctrl-C"
    );
    let mcs = t.gcs("MANUAL_CONTROL");
    assert!(
        mcs.iter().any(|r| r.t < sent_int && r.int("r") > 0),
        "it was searching"
    );
    let disarm = t
        .gcs("COMMAND_LONG")
        .iter()
        .rfind(|r| r.int("command") == 400)
        .map(|r| r.t)
        .unwrap();
    assert!(
        mcs.iter()
            .filter(|r| r.t >= disarm - 0.05)
            .all(|r| r.is_neutral()),
        "neutral before disarm"
    );
    assert!(
        disarm - sent_int < 1.0,
        "disarm {:.2} s after Ctrl-C",
        disarm - sent_int
    );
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
