//! `diverlink run` end to end against a pymavlink vehicle on loopback (`tests/peers/vehicle.py`), with
//! scripted decisions (`--decisions`) standing in for the engine; `mavlink_run_engine` runs the real one.
//!
//! Needs `DIVERLINK_PYTHON` (`source .venv/diverlink.env` after `bash scripts/setup.sh`).

use crate::peer;
use crate::run_common;

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use diverlink::ardusub::ControlMap;
use diverlink::ardusub::manual_control::for_command;
use diverlink::keypoints::{Frame, Layout, Part};
use diverlink::sdg11::write_array_npy;
use peer::{Peer, Record, Transcript, median_gap};
use run_common::{FPS, assert_in_range, bin, logged_sticks, read_log, run, text};
use serde_json::Value;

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
        stdout.contains("Engaged.Executing") && stdout.contains(&format!("z={}", heave_z(-0.4))),
        "descent 0.4 -> z = {} at ArduSub's default parameters: {stdout}",
        heave_z(-0.4)
    );
    assert!(stdout.contains("disarm (dry run)"), "{stdout}");
}

/// `diverlink run` in the background, its stderr read line by line as it comes.
struct Running {
    child: Child,
    stderr: mpsc::Receiver<String>,
    said: Vec<String>,
}

impl Running {
    fn start(args: &[&str]) -> Running {
        let mut child = Command::new(bin())
            .arg("run")
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start diverlink");
        let (tx, stderr) = mpsc::channel();
        let pipe = child.stderr.take().expect("piped stderr");
        std::thread::spawn(move || {
            for line in BufReader::new(pipe).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Running {
            child,
            stderr,
            said: Vec::new(),
        }
    }

    /// Wait for a line of stderr containing `text`.
    fn wait_for(&mut self, text: &str, within: Duration) {
        let end = Instant::now() + within;
        while !self.said.iter().any(|l| l.contains(text)) {
            let left = end.saturating_duration_since(Instant::now());
            match self.stderr.recv_timeout(left) {
                Ok(line) => self.said.push(line),
                Err(_) => panic!("no {text:?} on stderr within {within:?}: {:?}", self.said),
            }
        }
    }

    /// Send `signal` (`TERM`, `INT`, `HUP`, `KILL`); returns when, in Unix seconds.
    fn signal(&self, signal: &str) -> f64 {
        let at = peer::unix_now();
        let kill = Command::new("kill")
            .args([&format!("-{signal}"), &self.child.id().to_string()])
            .status()
            .expect("kill");
        assert!(kill.success(), "kill -{signal}");
        at
    }

    /// Wait for the exit, at most `within`; returns the exit status and everything said on stderr.
    fn exit(mut self, within: Duration) -> (ExitStatus, String) {
        let end = Instant::now() + within;
        let status = loop {
            if let Some(s) = self.child.try_wait().expect("wait") {
                break s;
            }
            if Instant::now() > end {
                let _ = self.child.kill();
                panic!(
                    "diverlink run still running {within:?} after the signal: {:?}",
                    self.said
                );
            }
            std::thread::sleep(Duration::from_millis(10));
        };
        self.said.extend(self.stderr.try_iter());
        (status, self.said.join("\n"))
    }
}

/// The last COMMAND_LONG 400 with param1 = 0 (disarm), in peer time.
fn disarm_time(t: &Transcript) -> Option<f64> {
    t.gcs("COMMAND_LONG")
        .iter()
        .rfind(|r| r.int("command") == 400 && r.float("param1") == 0.0)
        .map(|r| r.t)
}

/// A run searching (yawing right, r = 150) against a pymavlink vehicle, stopped by `signal` 3 s in.
/// Checks what every stopping signal must give: the exit status 128 + signo, nothing but neutral from
/// 0.3 s after the signal on, neutral last, disarmed within a second, and a log whose `end` names the
/// signal.
fn stop_mid_search(signal: &str, code: i32) {
    let dir = tempfile::tempdir().expect("tmp");
    let source = recording(dir.path(), 20.0, None, "");
    let plan = decisions(
        dir.path(),
        &[r#"{"t": 0.0, "gesture": "NONE", "confidence": 0.9}"#],
    );
    let log = dir.path().join("run.jsonl");
    let peer = Peer::start(&["--vehicle", "--duration", "30"]);
    let addr = format!("udpout:127.0.0.1:{}", peer.port);
    let mut running = Running::start(&[
        "--source",
        source.to_str().unwrap(),
        "--decisions",
        plan.to_str().unwrap(),
        "--mavlink",
        &addr,
        "--log",
        log.to_str().unwrap(),
    ]);
    running.wait_for("in ALT_HOLD, armed", Duration::from_secs(15));
    std::thread::sleep(Duration::from_millis(2000));
    let sent = running.signal(signal);
    let (status, stderr) = running.exit(Duration::from_secs(10));
    let t = peer.finish();
    assert_eq!(
        t.commands(),
        vec![(400, 1, 0), (176, 1, 2), (400, 0, 0)],
        "arm, ALT_HOLD, disarm on SIG{signal}: {stderr}"
    );
    assert!(!t.armed_at_end, "the vehicle is still armed after SIG{signal}");
    let mcs = t.gcs("MANUAL_CONTROL");
    assert!(
        mcs.iter().any(|r| r.t < sent && r.int("r") == 150),
        "it was searching when SIG{signal} came"
    );
    let late: Vec<_> = mcs
        .iter()
        .filter(|r| r.t >= sent + 0.3 && !r.is_neutral())
        .map(|r| (r.t - sent, r.sticks()))
        .collect();
    assert!(
        late.is_empty(),
        "motion after SIG{signal} (s after it, sticks): {late:?}"
    );
    assert!(
        mcs.last().is_some_and(|r| r.is_neutral() && r.t > sent),
        "the last MANUAL_CONTROL must be a neutral one after SIG{signal}: {:?}",
        mcs.last()
    );
    let disarm = disarm_time(&t).expect("a disarm");
    assert!(
        disarm > sent && disarm - sent < 1.0,
        "disarm {:.2} s after SIG{signal}",
        disarm - sent
    );
    assert_eq!(status.code(), Some(code), "SIG{signal}: {stderr}");
    let entries = read_log(&log);
    let end = entries.last().expect("a log");
    assert_eq!(end["kind"], "end", "{end}");
    assert_eq!(end["reason"], format!("interrupted by SIG{signal}"), "{end}");
    assert_eq!(end["signal"], format!("SIG{signal}"), "{end}");
}

#[test]
fn ctrl_c_stops_neutral_and_disarms() {
    stop_mid_search("INT", 130);
}

#[test]
fn sigterm_mid_search_stops_neutral_and_disarms() {
    stop_mid_search("TERM", 143);
}

/// SIGHUP does not reload anything yet: it stops the run like SIGTERM.
#[test]
fn sighup_stops_the_same_way() {
    stop_mid_search("HUP", 129);
}

#[test]
fn a_signal_while_waiting_for_the_heartbeat_exits_at_once() {
    let dir = tempfile::tempdir().expect("tmp");
    let source = recording(dir.path(), 2.0, None, "");
    let plan = decisions(dir.path(), &[r#"{"t": 0.0, "gesture": "NONE"}"#]);
    for (signal, code) in [("TERM", 143), ("INT", 130)] {
        let log = dir.path().join(format!("run-{signal}.jsonl"));
        // Nobody on the other end: the run waits for a HEARTBEAT for up to 30 s.
        let addr = format!("udpin:127.0.0.1:{}", peer::free_udp_port());
        let mut running = Running::start(&[
            "--source",
            source.to_str().unwrap(),
            "--decisions",
            plan.to_str().unwrap(),
            "--mavlink",
            &addr,
            "--wait-heartbeat",
            "30",
            "--log",
            log.to_str().unwrap(),
        ]);
        running.wait_for("waiting for the vehicle", Duration::from_secs(15));
        std::thread::sleep(Duration::from_millis(300));
        let sent = Instant::now();
        running.signal(signal);
        let (status, stderr) = running.exit(Duration::from_secs(5));
        assert!(
            sent.elapsed() < Duration::from_secs(1),
            "SIG{signal} took {:?} to stop the wait: {stderr}",
            sent.elapsed()
        );
        assert_eq!(status.code(), Some(code), "SIG{signal}: {stderr}");
        let entries = read_log(&log);
        let kinds: Vec<&str> = entries.iter().filter_map(|e| e["kind"].as_str()).collect();
        assert_eq!(kinds, vec!["end"], "nothing started: {entries:?}");
        assert_eq!(entries[0]["reason"], format!("interrupted by SIG{signal}"));
    }
}

#[test]
fn ctrl_c_while_arming_leaves_the_vehicle_disarmed() {
    let dir = tempfile::tempdir().expect("tmp");
    let source = recording(dir.path(), 20.0, None, "");
    let plan = decisions(dir.path(), &[r#"{"t": 0.0, "gesture": "NONE"}"#]);
    // The vehicle takes 2 s to arm after the command: the signal comes in between.
    let peer = Peer::start(&["--vehicle", "--arm-delay", "2.0", "--duration", "30"]);
    let addr = format!("udpout:127.0.0.1:{}", peer.port);
    let mut running = Running::start(&[
        "--source",
        source.to_str().unwrap(),
        "--decisions",
        plan.to_str().unwrap(),
        "--mavlink",
        &addr,
    ]);
    running.wait_for("waiting for the vehicle", Duration::from_secs(15));
    std::thread::sleep(Duration::from_millis(800));
    let sent = running.signal("INT");
    let (status, stderr) = running.exit(Duration::from_secs(10));
    let t = peer.finish();
    assert_eq!(status.code(), Some(130), "{stderr}");
    let arm = t
        .gcs("COMMAND_LONG")
        .iter()
        .find(|r| r.int("command") == 400 && r.float("param1") == 1.0)
        .map(|r| r.t)
        .expect("an arm command");
    let armed = t.armed_at.expect("the vehicle armed");
    assert!(
        arm < sent && sent < armed,
        "the signal must come while arming: arm sent {arm:.2}, signal {sent:.2}, armed {armed:.2}"
    );
    // The arm under way finishes and is undone; the mode change it had not reached is not made.
    assert_eq!(t.commands(), vec![(400, 1, 0), (400, 0, 0)], "{stderr}");
    assert!(!t.armed_at_end, "left armed: {stderr}");
    let mcs = t.gcs("MANUAL_CONTROL");
    assert!(!mcs.is_empty() && mcs.iter().all(|r| r.is_neutral()));
}

#[test]
fn a_killed_run_keeps_every_logged_line() {
    let dir = tempfile::tempdir().expect("tmp");
    let source = recording(dir.path(), 20.0, Some(1.0), "");
    let plan = decisions(
        dir.path(),
        &[
            r#"{"t": 0.0, "gesture": "NONE", "confidence": 0.9}"#,
            r#"{"t": 2.0, "gesture": "ASCEND", "confidence": 0.9}"#,
            r#"{"t": 2.5, "gesture": "OKAY", "confidence": 0.9}"#,
            r#"{"t": 3.0, "gesture": "NONE", "confidence": 0.9}"#,
        ],
    );
    let log = dir.path().join("run.jsonl");
    let running = Running::start(&[
        "--source",
        source.to_str().unwrap(),
        "--decisions",
        plan.to_str().unwrap(),
        "--dry-run",
        "--log",
        log.to_str().unwrap(),
    ]);
    std::thread::sleep(Duration::from_millis(4000));
    running.signal("KILL");
    let (status, _) = running.exit(Duration::from_secs(5));
    assert_eq!(status.code(), None, "killed");
    let text = std::fs::read_to_string(&log).expect("log");
    let lines: Vec<&str> = text.lines().collect();
    // Only the line being written when the kill came may be cut short.
    let whole = if text.ends_with('\n') {
        lines.len()
    } else {
        lines.len().saturating_sub(1)
    };
    let entries: Vec<Value> = lines[..whole]
        .iter()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l:?}\n{text}")))
        .collect();
    let kinds: Vec<&str> = entries.iter().filter_map(|e| e["kind"].as_str()).collect();
    for k in ["start", "transition", "decision", "command"] {
        assert!(
            kinds.contains(&k),
            "no {k} line in the killed run's log: {text:?}"
        );
    }
    // The ascent (2.5 s in, confirmed by OKAY) was logged before the kill at 4 s.
    assert!(
        entries
            .iter()
            .any(|e| e["kind"] == "transition" && e["to"] == "Engaged.Executing"),
        "{text}"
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
