//! `diverlink run` on a video source end to end: a short MP4 made from a parity photograph goes through
//! the MediaPipe extractor, the engine and a dry-run mission, and comes back as an annotated MP4. Needs
//! `bash scripts/setup-vision.sh`.
#![cfg(feature = "video")]

mod vision_common;

use std::path::Path;
use std::process::Command;

use opencv::core::Mat;
use opencv::prelude::*;
use opencv::videoio::{self, VideoCapture};
use serde_json::Value;
use vision_common::{model_dir, write_drifting_video};

const FRAMES: usize = 12;

/// Frames actually decoded from `path` (not the container's claim), and their size.
fn decode(path: &Path) -> (usize, Vec<(i32, i32)>) {
    let mut cap = VideoCapture::from_file(path.to_str().expect("utf-8"), videoio::CAP_ANY).expect("open");
    assert!(
        cap.is_opened().expect("is_opened"),
        "{} does not open",
        path.display()
    );
    let mut sizes = Vec::new();
    let mut m = Mat::default();
    while cap.read(&mut m).expect("read") && !m.empty() {
        sizes.push((m.cols(), m.rows()));
    }
    (sizes.len(), sizes)
}

#[test]
fn run_on_video_writes_one_annotated_frame_per_engine_step() {
    let models = model_dir();
    let dir = tempfile::tempdir().expect("tempdir");
    let video = dir.path().join("diver.mp4");
    let out = dir.path().join("annotated.mp4");
    let log = dir.path().join("run.jsonl");
    let (w, h) = write_drifting_video(&video, FRAMES);

    let o = Command::new(env!("CARGO_BIN_EXE_diverlink"))
        .arg("run")
        .arg("--source")
        .arg(&video)
        .arg("--annotate")
        .arg(&out)
        .arg("--log")
        .arg(&log)
        .arg("--models")
        .arg(&models)
        .args(["--dry-run", "--no-arm", "--speed", "1000", "--linger", "0"])
        .stdin(std::process::Stdio::null())
        .output()
        .expect("start diverlink");
    let text = format!(
        "stdout:\n{}\nstderr:\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(o.status.success(), "diverlink run failed\n{text}");

    let (n, sizes) = decode(&out);
    assert_eq!(n, FRAMES, "annotated video frames\n{text}");
    assert!(
        sizes.iter().all(|s| *s == (w, h)),
        "annotated sizes {sizes:?}, source {w}x{h}"
    );

    let lines: Vec<Value> = std::fs::read_to_string(&log)
        .expect("run log")
        .lines()
        .map(|l| serde_json::from_str(l).expect("log line is JSON"))
        .collect();
    let kind = |k: &str| {
        lines
            .iter()
            .find(|l| l["kind"] == k)
            .unwrap_or_else(|| panic!("no {k} line"))
    };
    let start = kind("start");
    assert_eq!(start["frames"], FRAMES as u64, "start line: {start}");
    assert_eq!(start["fps"], 30.0, "start line: {start}");
    let end = kind("end");
    assert_eq!(end["reason"], "finished", "end line: {end}");
    assert_eq!(end["annotated_frames"], FRAMES as u64, "end line: {end}");
    let engine = &end["engine"];
    assert_eq!(engine["frames_in"], FRAMES as u64, "engine stats: {engine}");
    assert_eq!(engine["frames_accepted"], FRAMES as u64, "engine stats: {engine}");
    // The photograph shows a person: the extractor must have found them in every frame.
    assert_eq!(engine["empty_frames"], 0, "engine stats: {engine}");
}
