//! Helpers shared by the `mavlink_run*` integration tests: start `diverlink run` with a deadline, read its
//! JSONL log, and summarise what the pymavlink peer decoded. The test crate declares `mod peer` itself.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use diverlink::keypoints::{Frame, Layout, Part};
use diverlink::sdg11::write_array_npy;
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

/// Start `diverlink run` with `args`, no stdin, stderr piped and stdout as given.
pub fn spawn(args: &[&str], stdout: Stdio) -> Child {
    Command::new(bin())
        .arg("run")
        .args(args)
        .stdin(Stdio::null())
        .stdout(stdout)
        .stderr(Stdio::piped())
        .spawn()
        .expect("start diverlink")
}

pub fn run(args: &[&str], timeout: Duration) -> Output {
    let mut child = spawn(args, Stdio::piped());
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

/// A diver whose pose fills the box [0.35, 0.65]²: centred, size 0.30 (the mission's follow target), so
/// the box controller asks for no motion and Approach hands over to Engaged at once.
pub fn diver_frame() -> Frame {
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
pub fn recording(dir: &Path, secs: f64, diver_from: Option<f64>, csv: &str) -> PathBuf {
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

/// A decision file of these JSON lines (`diverlink run --decisions`).
pub fn decisions(dir: &Path, lines: &[&str]) -> PathBuf {
    let p = dir.join("decisions.jsonl");
    std::fs::write(&p, lines.join("\n") + "\n").expect("write decisions");
    p
}

/// A decision file that signs `gesture` at 2.0 s and confirms it with OKAY at 2.5 s (the mission's
/// gesture mode), with None before and from 3.0 s on.
pub fn confirmed(dir: &Path, gesture: &str) -> PathBuf {
    let sign = format!(r#"{{"t": 2.0, "gesture": "{gesture}", "confidence": 0.9}}"#);
    decisions(
        dir,
        &[
            r#"{"t": 0.0, "gesture": "NONE", "confidence": 0.9}"#,
            &sign,
            r#"{"t": 2.5, "gesture": "OKAY", "confidence": 0.9}"#,
            r#"{"t": 3.0, "gesture": "NONE", "confidence": 0.9}"#,
        ],
    )
}
