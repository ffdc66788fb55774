//! Helpers shared by the `mavlink_run*` integration tests: start `diverlink run` with a deadline, read its
//! JSONL log, and summarise what the pymavlink peer decoded. The test crate declares `mod peer` itself.

use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

use crate::peer::Transcript;

pub const FPS: f64 = 30.0;

pub fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_diverlink")
}

pub fn read_log(path: &Path) -> Vec<Value> {
    std::fs::read_to_string(path)
        .expect("run log")
        .lines()
        .map(|l| serde_json::from_str(l).expect("log line is JSON"))
        .collect()
}

pub fn run(args: &[&str], timeout: Duration) -> Output {
    let mut child = Command::new(bin())
        .arg("run")
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start diverlink");
    let end = Instant::now() + timeout;
    while child.try_wait().expect("wait").is_none() {
        if Instant::now() > end {
            let _ = child.kill();
            panic!("diverlink run did not finish within {timeout:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().expect("output")
}

pub fn text(o: &Output) -> String {
    format!(
        "stdout:\n{}\nstderr:\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// The stick values the run log says were commanded, in order.
pub fn logged_sticks(entries: &[Value]) -> Vec<(i64, i64, i64, i64)> {
    entries
        .iter()
        .filter(|e| e["kind"] == "command")
        .map(|e| {
            let s = &e["sticks"];
            let g = |k: &str| s[k].as_i64().unwrap();
            (g("x"), g("y"), g("z"), g("r"))
        })
        .collect()
}

pub fn assert_in_range(t: &Transcript) {
    for r in t.gcs("MANUAL_CONTROL") {
        assert!(
            (-1000..=1000).contains(&r.int("x")) && (-1000..=1000).contains(&r.int("y")),
            "{r:?}"
        );
        assert!(
            (-1000..=1000).contains(&r.int("r")) && (0..=1000).contains(&r.int("z")),
            "{r:?}"
        );
        assert_eq!((r.int("target"), r.int("buttons")), (1, 0), "{r:?}");
    }
}
