//! `diverlink run` on a video source end to end: a short MP4 made from a parity photograph goes through
//! the MediaPipe extractor, the engine and a dry-run mission, and comes back as an annotated MP4. Needs
//! `bash scripts/setup-vision.sh`.

use crate::vision_common;

use std::io::Write;
use std::path::Path;
use std::time::{Duration, Instant};

use opencv::core::Mat;
use opencv::prelude::*;
use opencv::videoio::{self, VideoCapture};
use serde_json::Value;
use vision_common::{assert_still_after, dry_run, neutral, unix_now, wall, write_drifting_video};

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
    let dir = tempfile::tempdir().expect("tempdir");
    let video = dir.path().join("diver.mp4");
    let out = dir.path().join("annotated.mp4");
    let log = dir.path().join("run.jsonl");
    let (w, h) = write_drifting_video(&video, FRAMES);

    let o = dry_run(&video)
        .arg("--annotate")
        .arg(&out)
        .arg("--log")
        .arg(&log)
        .args(["--speed", "1000"])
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

/// A network camera that falls silent: raw BGR frames over TCP into a GStreamer pipeline
/// (`tcpclientsrc ! rawvideoparse ! appsink`, the shape of the BlueROV2's `udpsrc` camera), sent at 15 fps
/// although the caps say 30, for 4 s, and then nothing while the connection stays open. The run must keep
/// wall-clock time through both: the mission's time follows the wall clock while frames come at half
/// their nominal rate, and once they stop the engine reports the stall and the mission goes neutral within
/// the configured `stream.stall_after_s`, not when the pipeline finally ends.
#[test]
fn a_camera_that_falls_silent_gives_the_stall_and_neutral_on_time() {
    const W: usize = 160;
    const H: usize = 120;
    const STALL_AFTER: f64 = 0.4;
    assert!(
        diverlink::vision::source::has_gstreamer(),
        "this test needs an OpenCV built with GStreamer"
    );
    let dir = tempfile::tempdir().expect("tempdir");
    let log = dir.path().join("run.jsonl");
    let config = dir.path().join("engine.toml");
    let bundled =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("models/default/engine.toml"))
            .expect("models/default/engine.toml");
    let patched = bundled
        .replace("min_frames = 20", "min_frames = 5")
        .replace("stall_after_s = 0.5", &format!("stall_after_s = {STALL_AFTER}"));
    assert_ne!(
        patched, bundled,
        "engine.toml no longer has the values this test patches"
    );
    std::fs::write(&config, patched).expect("engine.toml");

    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    let port = listener.local_addr().expect("addr").port();
    let camera = std::thread::spawn(move || {
        let (mut conn, _) = listener.accept().expect("the pipeline connects");
        let mut frame = vec![0u8; W * H * 3];
        let start = Instant::now();
        let mut last_sent = 0.0;
        for i in 0..60u32 {
            frame
                .iter_mut()
                .enumerate()
                .for_each(|(j, b)| *b = (j as u32 / 7 + i) as u8);
            conn.write_all(&frame).expect("send a frame");
            last_sent = unix_now();
            std::thread::sleep(
                (start + Duration::from_secs_f64((i + 1) as f64 / 15.0))
                    .saturating_duration_since(Instant::now()),
            );
        }
        // Silent, with the connection open, then gone (end of stream).
        std::thread::sleep(Duration::from_millis(2500));
        drop(conn);
        last_sent
    });
    let pipeline = format!(
        "gst:tcpclientsrc host=127.0.0.1 port={port} ! rawvideoparse width={W} height={H} format=bgr \
         framerate=30/1 ! videoconvert ! appsink sync=false"
    );
    let o = dry_run(&pipeline)
        .arg("--config")
        .arg(&config)
        .arg("--log")
        .arg(&log)
        .output()
        .expect("start diverlink");
    let text = format!(
        "stdout:\n{}\nstderr:\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    let last_sent = camera.join().expect("camera thread");
    assert!(o.status.success(), "diverlink run failed\n{text}");

    let lines: Vec<Value> = std::fs::read_to_string(&log)
        .expect("run log")
        .lines()
        .map(|l| serde_json::from_str(l).expect("log line is JSON"))
        .collect();
    let decisions: Vec<&Value> = lines.iter().filter(|l| l["kind"] == "decision").collect();
    let first = decisions.first().expect("a decision");
    assert_eq!(first["stalled"], false, "{first}");
    let stall = decisions
        .iter()
        .find(|d| d["stalled"] == true)
        .unwrap_or_else(|| panic!("no stall in the log\n{text}\n{lines:?}"));
    let t = |v: &Value| v["t"].as_f64().expect("t");
    let late = wall(stall) - last_sent;
    assert!(
        (STALL_AFTER - 0.05..=STALL_AFTER + 0.4).contains(&late),
        "stall reported {late:.3} s after the camera's last frame (stall_after_s {STALL_AFTER})"
    );
    // Frames at half their nominal rate: mission time still keeps pace with the wall clock (stamped by
    // frame index it would advance half as fast). The first decision is logged once its frame has been
    // through the extractor, after the moment it was captured, hence the slack above 1.
    let (dt, dwall) = (t(stall) - t(first), wall(stall) - wall(first));
    assert!(
        (0.8..1.3).contains(&(dt / dwall)),
        "mission time advanced {dt:.2} s in {dwall:.2} s of wall clock"
    );
    let commands: Vec<&Value> = lines.iter().filter(|l| l["kind"] == "command").collect();
    let yaw = commands
        .iter()
        .position(|c| c["sticks"]["r"] == 150)
        .unwrap_or_else(|| panic!("Search never yawed while the frames came: {commands:?}"));
    let stopped = commands[yaw..]
        .iter()
        .find(|c| neutral(c))
        .unwrap_or_else(|| panic!("never neutral after the yaw: {commands:?}"));
    assert!(
        (wall(stopped) - wall(stall)).abs() <= 0.05,
        "neutral at {:.3}, stall at {:.3}: the stall must be what stops the yaw",
        wall(stopped),
        wall(stall)
    );
    assert_still_after(&commands, stall);
    let start = lines.iter().find(|l| l["kind"] == "start").expect("start line");
    assert_eq!(start["live"], true, "{start}");
    let end = lines.last().expect("end");
    assert_eq!(end["reason"], "finished", "{end}");
    let capture = &end["capture"];
    assert!(capture["captured"].as_u64().unwrap() >= 55, "{capture}");
    assert_eq!(
        capture["taken"].as_u64().unwrap() + capture["dropped"].as_u64().unwrap(),
        capture["captured"].as_u64().unwrap(),
        "{capture}"
    );
}

// ---- The BlueROV2's camera as RTP H.264 on UDP, and the annotated video sent back out as RTP ----
//
// These need GStreamer's command-line tools and plugins (gstreamer1.0-tools, -plugins-good, -ugly,
// gstreamer1.0-libav; scripts/setup-vision.sh installs them). Without them a test prints why and skips,
// unless DIVERLINK_REQUIRE_GSTREAMER=1 (as in .ci/run), where it fails.
