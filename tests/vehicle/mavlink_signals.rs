//! `diverlink run` stopped from outside, against a pymavlink vehicle on loopback: Ctrl-C, SIGTERM and
//! SIGHUP mid-search or while arming, a signal while it waits for the heartbeat, and a killed run. Every
//! stop must leave the vehicle neutral and disarmed, and the log whole.
//!
//! Needs `DIVERLINK_PYTHON` (`source .venv/diverlink.env` after `bash scripts/setup.sh`).

use crate::peer;
use crate::run_common;

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use peer::{Peer, Transcript};
use run_common::{confirmed, decisions, read_log, recording, spawn};
use serde_json::Value;

/// `diverlink run` in the background, its stderr read line by line as it comes.
struct Running {
    child: Child,
    stderr: mpsc::Receiver<String>,
    said: Vec<String>,
}

impl Running {
    fn start(args: &[&str]) -> Running {
        let mut child = spawn(args, Stdio::null());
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
    let plan = confirmed(dir.path(), "ASCEND");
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
