//! `diverlink run` on a video source end to end: a short MP4 made from a parity photograph goes through
//! the MediaPipe extractor, the engine and a dry-run mission, and comes back as an annotated MP4. Needs
//! `bash scripts/setup-vision.sh`.

use crate::vision_common;

use std::io::Write;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use opencv::core::Mat;
use opencv::prelude::*;
use opencv::videoio::{self, VideoCapture};
use serde_json::Value;
use vision_common::{model_dir, write_drifting_video};

const FRAMES: usize = 12;

fn unix_now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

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
    let models = model_dir();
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
    let o = Command::new(env!("CARGO_BIN_EXE_diverlink"))
        .arg("run")
        .arg("--source")
        .arg(&pipeline)
        .arg("--config")
        .arg(&config)
        .arg("--log")
        .arg(&log)
        .arg("--models")
        .arg(&models)
        .args(["--dry-run", "--no-arm", "--linger", "0"])
        .stdin(std::process::Stdio::null())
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
    let wall = |v: &Value| v["wall"].as_f64().expect("wall");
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
    let neutral = |c: &Value| c["sticks"]["z"] == 500 && c["sticks"]["r"] == 0 && c["sticks"]["x"] == 0;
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
    assert!(
        commands
            .iter()
            .filter(|c| wall(c) > wall(stall))
            .all(|c| neutral(c)),
        "motion after the stall: {commands:?}"
    );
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

mod rtp {
    use std::io::{BufRead, BufReader};
    use std::net::UdpSocket;
    use std::path::{Path, PathBuf};
    use std::process::{Child, Command, Stdio};
    use std::time::{Duration, Instant};

    use opencv::core::{Mat, Scalar};
    use opencv::prelude::*;
    use serde_json::Value;

    use super::unix_now;
    use super::vision_common::{model_dir, write_drifting_video};

    /// The elements the sender, the run and the receiver use.
    const ELEMENTS: [&str; 10] = [
        "udpsrc",
        "udpsink",
        "rtph264depay",
        "rtph264pay",
        "avdec_h264",
        "x264enc",
        "qtdemux",
        "avdec_mpeg4",
        "pngenc",
        "multifilesink",
    ];

    /// True when the GStreamer tools and elements are there; otherwise prints why and returns false, or
    /// fails the test under DIVERLINK_REQUIRE_GSTREAMER=1.
    fn gstreamer_ready() -> bool {
        let missing: Vec<&str> = ELEMENTS
            .iter()
            .copied()
            .filter(|e| {
                !Command::new("gst-inspect-1.0")
                    .args(["--exists", e])
                    .status()
                    .is_ok_and(|s| s.success())
            })
            .collect();
        let reason = if !diverlink::vision::source::has_gstreamer() {
            "this OpenCV build has no GStreamer".to_string()
        } else if missing.is_empty() {
            return true;
        } else {
            format!(
                "GStreamer elements missing (or gst-inspect-1.0 not installed): {}; run `bash \
                 scripts/setup-vision.sh`",
                missing.join(", ")
            )
        };
        assert!(
            std::env::var("DIVERLINK_REQUIRE_GSTREAMER").as_deref() != Ok("1"),
            "DIVERLINK_REQUIRE_GSTREAMER=1 and {reason}"
        );
        eprintln!("SKIPPED: {reason}");
        false
    }

    /// A UDP port free at the moment.
    fn free_port() -> u16 {
        UdpSocket::bind("127.0.0.1:0")
            .and_then(|s| s.local_addr())
            .expect("a free UDP port")
            .port()
    }

    fn read_log(path: &Path) -> Vec<Value> {
        std::fs::read_to_string(path)
            .unwrap_or_default()
            .lines()
            .filter_map(|l| serde_json::from_str(l).ok())
            .collect()
    }

    fn interrupt(child: &Child) {
        let _ = Command::new("kill")
            .args(["-INT", &child.id().to_string()])
            .status();
    }

    fn wall(v: &Value) -> f64 {
        v["wall"].as_f64().expect("wall")
    }

    fn neutral(c: &Value) -> bool {
        let s = &c["sticks"];
        s["x"] == 0 && s["y"] == 0 && s["z"] == 500 && s["r"] == 0
    }

    /// A `gst-launch-1.0` sender streams a video of a person (the `bus_man` photograph, drifting) as RTP
    /// H.264 to a loopback port, as BlueOS streams the BlueROV2's camera; `diverlink run --source
    /// rtp:PORT` turns it into keypoints, decisions and mission commands. Then the sender stops: the run
    /// must report the engine's stall, and the mission go neutral, within `stream.stall_after_s` of the
    /// last frame, or at worst as soon as the frame being extracted then is done (the longest
    /// capture-to-decision latency the run measured), not sit in its state as in issue 12.
    #[test]
    fn rtp_from_a_gstreamer_sender_gives_decisions_then_the_stall_and_neutral_when_it_stops() {
        const STALL_AFTER: f64 = 0.4;
        // 8 s at 30 fps: enough for a few decisions even from a debug build on a loaded machine.
        const FRAMES: usize = 240;
        if !gstreamer_ready() {
            return;
        }
        let models = model_dir();
        let dir = tempfile::tempdir().expect("tempdir");
        let video = dir.path().join("diver.mp4");
        let log = dir.path().join("run.jsonl");
        let config = dir.path().join("engine.toml");
        write_drifting_video(&video, FRAMES);
        let bundled =
            std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("models/default/engine.toml"))
                .expect("models/default/engine.toml");
        // Few frames to a decision, and no window reset between frames a slow extraction spaces out.
        let patched = bundled
            .replace("min_frames = 20", "min_frames = 3")
            .replace("stall_after_s = 0.5", &format!("stall_after_s = {STALL_AFTER}"))
            .replace("reset_after_gap_s = 1.0", "reset_after_gap_s = 10.0");
        assert_ne!(
            patched, bundled,
            "engine.toml no longer has the values this test patches"
        );
        std::fs::write(&config, patched).expect("engine.toml");

        let port = free_port();
        let mut run = Command::new(env!("CARGO_BIN_EXE_diverlink"))
            .arg("run")
            .arg("--source")
            .arg(format!("rtp:{port}"))
            .arg("--config")
            .arg(&config)
            .arg("--log")
            .arg(&log)
            .arg("--models")
            .arg(&models)
            .args(["--dry-run", "--no-arm", "--linger", "0"])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start diverlink");
        // Drained as it comes, so that the run never waits on a full pipe.
        let mut err_pipe = run.stderr.take().expect("stderr");
        let stderr_text = std::thread::spawn(move || {
            let mut s = String::new();
            let _ = std::io::Read::read_to_string(&mut err_pipe, &mut s);
            s
        });
        // The run listens once its pipeline has bound the port (which then cannot be bound again).
        let listening = Instant::now() + Duration::from_secs(60);
        while UdpSocket::bind(("0.0.0.0", port)).is_ok() {
            assert!(
                Instant::now() < listening,
                "diverlink never listened on UDP {port}"
            );
            assert!(
                run.try_wait().expect("wait").is_none(),
                "diverlink ended before listening"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
        let sent = Command::new("gst-launch-1.0")
            .arg("-q")
            .arg("filesrc")
            .arg(format!("location={}", video.display()))
            .args([
                "!",
                "qtdemux",
                "!",
                "avdec_mpeg4",
                "!",
                "videoconvert",
                "!",
                "x264enc",
            ])
            .args([
                "tune=zerolatency",
                "speed-preset=ultrafast",
                "key-int-max=15",
                "!",
            ])
            .args([
                "rtph264pay",
                "config-interval=-1",
                "pt=96",
                "!",
                "udpsink",
                "host=127.0.0.1",
            ])
            .arg(format!("port={port}"))
            .status()
            .expect("start gst-launch-1.0");
        // udpsink paces the packets at the video's 30 fps: the last one left just before the sender ended.
        let sender_end = unix_now();
        assert!(sent.success(), "the sender failed: {sent}");

        let deadline = Instant::now() + Duration::from_secs(30);
        let stalled = loop {
            let lines = read_log(&log);
            if let Some(s) = lines
                .iter()
                .find(|l| l["kind"] == "decision" && l["stalled"] == true)
            {
                break Some(s.clone());
            }
            if Instant::now() > deadline || run.try_wait().expect("wait").is_some() {
                break None;
            }
            std::thread::sleep(Duration::from_millis(50));
        };
        // The pilot's Ctrl-C ends a live run (an RTP stream has no end of its own).
        interrupt(&run);
        run.wait().expect("diverlink ends");
        let stderr = stderr_text.join().expect("stderr reader");
        let lines = read_log(&log);
        let stall = &stalled.unwrap_or_else(|| panic!("no stall in the log\n{stderr}\n{lines:?}"));

        let start = lines.iter().find(|l| l["kind"] == "start").expect("start line");
        assert_eq!(start["live"], true, "{start}");
        assert!(
            start["name"]
                .as_str()
                .is_some_and(|n| n.contains(&format!(":{port}"))),
            "{start}"
        );
        let end = lines.last().expect("end line");
        assert_eq!(end["kind"], "end", "{end}");
        assert_eq!(end["reason"], "interrupted by SIGINT", "{end}");
        let engine = &end["engine"];
        let frames_in = engine["frames_in"].as_u64().expect("frames_in");
        assert!(frames_in >= 2, "the engine got {frames_in} frames\n{stderr}");
        assert!(
            engine["empty_frames"].as_u64().expect("empty_frames") < frames_in,
            "no keypoints in any frame of a video of a person: {engine}"
        );
        let _decided = lines
            .iter()
            .find(|l| l["kind"] == "decision" && l["stalled"] == false)
            .unwrap_or_else(|| panic!("the engine never decided\n{stderr}"));
        assert!(
            lines
                .iter()
                .any(|l| l["kind"] == "transition" && l["from"] == "Idle" && l["to"] == "Search"),
            "the mission never started searching: {lines:?}"
        );

        let capture = &end["capture"];
        let captured = capture["captured"].as_u64().expect("captured");
        assert!(captured >= frames_in, "{capture}");
        assert_eq!(
            capture["taken"].as_u64().unwrap() + capture["dropped"].as_u64().unwrap(),
            captured,
            "{capture}"
        );
        let latency = &capture["latency"];
        let (p50, p99, max) = (
            latency["p50_ms"].as_f64().expect("p50"),
            latency["p99_ms"].as_f64().expect("p99"),
            latency["max_ms"].as_f64().expect("max"),
        );
        assert_eq!(latency["frames"].as_u64(), Some(frames_in), "{latency}");
        assert!(0.0 < p50 && p50 <= p99 && p99 <= max, "{latency}");
        assert!(
            stderr.contains(&format!("{captured} frames captured")) && stderr.contains("p99"),
            "the run's summary line is missing\n{stderr}"
        );

        // On time: after the sender stopped, and within the stall time (plus a control period) of the
        // last frame, unless a frame still being extracted held the loop up to `max` after its capture.
        let late = wall(stall) - sender_end;
        let bound = STALL_AFTER.max(max / 1000.0) + 0.1 + 0.25;
        assert!(
            (0.0..=bound).contains(&late),
            "stall {late:.3} s after the sender stopped (stall_after_s {STALL_AFTER}, longest frame \
             {max:.0} ms, bound {bound:.2} s)"
        );
        let commands: Vec<&Value> = lines.iter().filter(|l| l["kind"] == "command").collect();
        let last_before = commands.iter().rev().find(|c| wall(c) <= wall(stall) + 0.05);
        assert!(
            last_before.is_some_and(|c| neutral(c)),
            "not neutral at the stall: {last_before:?}"
        );
        assert!(
            commands
                .iter()
                .filter(|c| wall(c) > wall(stall))
                .all(|c| neutral(c)),
            "motion after the stall: {commands:?}"
        );
    }

    /// A plain white video: anything dark in a frame of the stream is the overlay.
    fn write_white_video(path: &Path, frames: usize, w: i32, h: i32) {
        let white =
            Mat::new_rows_cols_with_default(h, w, opencv::core::CV_8UC3, Scalar::all(255.0)).expect("frame");
        let mut writer = diverlink::vision::AnnotatedWriter::create(path, 30.0, w, h).expect("writer");
        for _ in 0..frames {
            writer.write(&white).expect("write");
        }
        assert_eq!(writer.finish().expect("finish"), frames as u64);
    }

    fn pngs(dir: &Path) -> Vec<PathBuf> {
        let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
            .map(|d| d.filter_map(|e| e.ok().map(|e| e.path())).collect())
            .unwrap_or_default();
        v.retain(|p| p.extension().is_some_and(|e| e == "png"));
        v.sort();
        v
    }

    /// `--stream-out rtp://127.0.0.1:PORT`: a GStreamer receiver on loopback decodes the annotated frames,
    /// at the source's size, with the overlay drawn on them.
    #[test]
    fn the_annotated_video_goes_out_as_rtp_and_a_gstreamer_receiver_decodes_it() {
        const FRAMES: usize = 15;
        const W: i32 = 320;
        const H: i32 = 240;
        if !gstreamer_ready() {
            return;
        }
        let models = model_dir();
        let dir = tempfile::tempdir().expect("tempdir");
        let video = dir.path().join("white.mp4");
        let received = dir.path().join("received");
        std::fs::create_dir(&received).expect("mkdir");
        write_white_video(&video, FRAMES, W, H);
        let port = free_port();
        let mut receiver = Command::new("gst-launch-1.0")
            .arg("-e")
            .arg("udpsrc")
            .arg(format!("port={port}"))
            .arg("caps=application/x-rtp,media=video,clock-rate=90000,encoding-name=H264,payload=96")
            .args([
                "!",
                "rtph264depay",
                "!",
                "avdec_h264",
                "!",
                "videoconvert",
                "!",
                "pngenc",
                "!",
            ])
            .arg("multifilesink")
            .arg(format!("location={}/%05d.png", received.display()))
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("start gst-launch-1.0");
        // Listening once it says it is playing (udpsrc binds its port before that).
        let mut out = BufReader::new(receiver.stdout.take().expect("stdout"));
        let mut line = String::new();
        while !line.contains("PLAYING") {
            line.clear();
            let n = out.read_line(&mut line).expect("receiver output");
            assert!(n > 0, "the receiver ended before playing");
        }
        std::thread::spawn(move || std::io::copy(&mut out, &mut std::io::sink()));

        let o = Command::new(env!("CARGO_BIN_EXE_diverlink"))
            .arg("run")
            .arg("--source")
            .arg(&video)
            .arg("--stream-out")
            .arg(format!("rtp://127.0.0.1:{port}"))
            .arg("--models")
            .arg(&models)
            .args(["--dry-run", "--no-arm", "--linger", "0"])
            .stdin(Stdio::null())
            .output()
            .expect("start diverlink");
        let stderr = String::from_utf8_lossy(&o.stderr).to_string();
        assert!(o.status.success(), "diverlink run failed\n{stderr}");
        assert!(
            stderr.contains(&format!(
                "streamed {FRAMES} annotated frames to rtp://127.0.0.1:{port}"
            )),
            "{stderr}"
        );
        // The last packets are on their way: wait until no new frame has come for a second.
        let mut count = (pngs(&received).len(), Instant::now());
        let give_up = Instant::now() + Duration::from_secs(20);
        while count.1.elapsed() < Duration::from_secs(1) && Instant::now() < give_up {
            std::thread::sleep(Duration::from_millis(100));
            let n = pngs(&received).len();
            if n != count.0 {
                count = (n, Instant::now());
            }
        }
        interrupt(&receiver);
        let _ = receiver.wait();

        let frames = pngs(&received);
        assert!(
            !frames.is_empty() && frames.len() <= FRAMES,
            "{} frames received of {FRAMES}\n{stderr}",
            frames.len()
        );
        for p in &frames {
            let img = opencv::imgcodecs::imread(p.to_str().expect("utf-8"), opencv::imgcodecs::IMREAD_COLOR)
                .expect("imread");
            assert_eq!((img.cols(), img.rows()), (W, H), "{}", p.display());
            // The overlay's dark text backgrounds on a white picture.
            let mut gray = Mat::default();
            opencv::imgproc::cvt_color_def(&img, &mut gray, opencv::imgproc::COLOR_BGR2GRAY).expect("gray");
            let mut dark = Mat::default();
            opencv::core::in_range(&gray, &Scalar::all(0.0), &Scalar::all(100.0), &mut dark).expect("range");
            let n = opencv::core::count_non_zero(&dark).expect("count");
            assert!(n > 1000, "{}: {n} dark pixels; no overlay drawn", p.display());
        }
    }
}

/// How a virtual camera looks at a photograph at time `t` (0..1 over the video): the source point at
/// the centre of the picture, source pixels per output pixel, roll and orbit (yaw about the subject,
/// radians) and a per-frame shake.
#[derive(Clone, Copy)]
struct Camera {
    cx: f64,
    cy: f64,
    scale: f64,
    roll: f64,
    orbit: f64,
    shake: (f64, f64, f64),
}

fn mul(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut out = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            out[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    out
}

/// Output pixel -> source pixel: centre, orbit (a yaw homography, focal length one picture width),
/// roll, scale, then the source point.
fn camera_matrix(c: &Camera, w: f64, h: f64) -> [[f64; 3]; 3] {
    let f = w;
    let (co, so) = (c.orbit.cos(), c.orbit.sin());
    let orbit = [[co, 0.0, f * so], [0.0, 1.0, 0.0], [-so / f, 0.0, co]];
    let roll = c.roll + c.shake.2;
    let (cr, sr) = (roll.cos(), roll.sin());
    let turn = [[cr, -sr, 0.0], [sr, cr, 0.0], [0.0, 0.0, 1.0]];
    let scale = [[c.scale, 0.0, 0.0], [0.0, c.scale, 0.0], [0.0, 0.0, 1.0]];
    let to_src = [
        [1.0, 0.0, c.cx + c.shake.0],
        [0.0, 1.0, c.cy + c.shake.1],
        [0.0, 0.0, 1.0],
    ];
    let centre = [[1.0, 0.0, -w / 2.0], [0.0, 1.0, -h / 2.0], [0.0, 0.0, 1.0]];
    mul(&to_src, &mul(&scale, &mul(&turn, &mul(&orbit, &centre))))
}

/// A 16:9 video of `photo` (a file under models/mediapipe/images) through a moving camera.
fn write_camera_video(path: &Path, photo: &str, frames: usize, camera: impl Fn(f64, usize) -> Camera) {
    let src_path = model_dir().join("images").join(photo);
    let src = opencv::imgcodecs::imread(
        src_path.to_str().expect("utf-8 path"),
        opencv::imgcodecs::IMREAD_COLOR,
    )
    .expect("imread");
    assert!(
        !src.empty(),
        "{} is missing; run `bash scripts/setup-vision.sh` first",
        src_path.display()
    );
    let (w, h) = (640, 360);
    let mut writer = diverlink::vision::AnnotatedWriter::create(path, 30.0, w, h).expect("writer");
    for i in 0..frames {
        let t = i as f64 / (frames - 1).max(1) as f64;
        let m = camera_matrix(&camera(t, i), w as f64, h as f64);
        let m = Mat::from_slice_2d(&m).expect("matrix");
        let mut out = Mat::default();
        opencv::imgproc::warp_perspective(
            &src,
            &mut out,
            &m,
            opencv::core::Size::new(w, h),
            opencv::imgproc::INTER_LINEAR | opencv::imgproc::WARP_INVERSE_MAP,
            opencv::core::BORDER_REPLICATE,
            opencv::core::Scalar::default(),
        )
        .expect("warp");
        writer.write(&out).expect("write");
    }
    assert_eq!(writer.finish().expect("finish"), frames as u64);
}

/// A deterministic shake: small jumps of position (source pixels) and roll, new on every frame.
fn shake(i: usize, px: f64, rad: f64) -> (f64, f64, f64) {
    let r = |k: u64| {
        let x = (i as u64 + 1)
            .wrapping_mul(6364136223846793005)
            .wrapping_add(k * 1442695040888963407);
        ((x >> 33) % 2001) as f64 / 1000.0 - 1.0
    };
    (px * r(1), px * r(2), rad * r(3))
}

/// Real footage of people who are not signalling, through the camera motions an ROV's camera makes:
/// the shipped bundle, with its tuned config, through `diverlink run --dry-run --log` as a user runs it,
/// must fire no command. Before the joint rejection every such video fired a dynamic sign (RIGHT or YOU
/// with the ST-TR sure of it and no hand for the MLP), most of them as the window filled.
#[test]
fn people_not_signalling_under_camera_motion_fire_no_command() {
    const FRAMES: usize = 150;
    let models = model_dir();
    let dir = tempfile::tempdir().expect("tempdir");
    type CameraPath = fn(f64, usize) -> Camera;
    let videos: [(&str, &str, CameraPath); 5] = [
        // The bench video's camera: a slow pan and zoom over the people at the bus.
        ("bus_pan_zoom", "bus.jpg", |t, _| Camera {
            cx: 300.0 + 200.0 * t,
            cy: 640.0,
            scale: (620.0 - 140.0 * (std::f64::consts::PI * t).sin()) / 360.0,
            roll: 0.0,
            orbit: 0.0,
            shake: (0.0, 0.0, 0.0),
        }),
        ("astronaut_roll", "astronaut.png", |t, _| Camera {
            cx: 256.0,
            cy: 250.0,
            scale: 300.0 / 360.0,
            roll: 0.25 * (std::f64::consts::TAU * 1.5 * t).sin(),
            orbit: 0.0,
            shake: (0.0, 0.0, 0.0),
        }),
        ("astronaut_orbit", "astronaut.png", |t, _| Camera {
            cx: 256.0,
            cy: 250.0,
            scale: (300.0 - 30.0 * t) / 360.0,
            roll: 0.0,
            orbit: 0.35 * (std::f64::consts::TAU * t).sin(),
            shake: (0.0, 0.0, 0.0),
        }),
        ("astronaut_shake", "astronaut.png", |_, i| Camera {
            cx: 256.0,
            cy: 250.0,
            scale: 300.0 / 360.0,
            roll: 0.0,
            orbit: 0.0,
            shake: shake(i, 8.0, 0.03),
        }),
        // Everything at once over the man at the bus: drifting, orbiting, rolling and shaking.
        ("bus_orbit_roll_shake", "bus.jpg", |t, i| Camera {
            cx: 300.0 + 60.0 * t,
            cy: 640.0,
            scale: 560.0 / 360.0,
            roll: 0.15 * (std::f64::consts::TAU * t).sin(),
            orbit: 0.3 * (std::f64::consts::TAU * 0.5 * t).sin(),
            shake: shake(i, 6.0, 0.02),
        }),
    ];
    let mut fired = Vec::new();
    for (name, photo, camera) in videos {
        let video = dir.path().join(format!("{name}.mp4"));
        let log = dir.path().join(format!("{name}.jsonl"));
        write_camera_video(&video, photo, FRAMES, camera);
        let o = Command::new(env!("CARGO_BIN_EXE_diverlink"))
            .arg("run")
            .arg("--source")
            .arg(&video)
            .arg("--log")
            .arg(&log)
            .arg("--models")
            .arg(&models)
            .args(["--dry-run", "--no-arm", "--speed", "1000", "--linger", "0"])
            .stdin(std::process::Stdio::null())
            .output()
            .expect("start diverlink");
        assert!(
            o.status.success(),
            "diverlink run on {name} failed\nstderr:\n{}",
            String::from_utf8_lossy(&o.stderr)
        );
        let lines: Vec<Value> = std::fs::read_to_string(&log)
            .expect("run log")
            .lines()
            .map(|l| serde_json::from_str(l).expect("log line is JSON"))
            .collect();
        let end = lines.iter().find(|l| l["kind"] == "end").expect("end line");
        let engine = &end["engine"];
        assert_eq!(engine["frames_accepted"], FRAMES as u64, "{name}: {engine}");
        // The videos must show someone: a scene the extractor finds nobody in proves nothing.
        assert!(
            engine["empty_frames"].as_u64().expect("empty_frames") < FRAMES as u64 / 10,
            "{name}: the extractor found nobody: {engine}"
        );
        for d in lines
            .iter()
            .filter(|l| l["kind"] == "decision" && l["fired"] == true)
        {
            fired.push(format!(
                "{name}: {} {:.2} at {} s (ST-TR {}, MLP {}, motion {})",
                d["gesture"],
                d["confidence"],
                d["t"],
                d["detail"]["sttr"],
                d["detail"]["mlp"],
                d["detail"]["motion"]
            ));
        }
    }
    assert!(
        fired.is_empty(),
        "commands fired with no one signalling:\n{}",
        fired.join("\n")
    );
}
