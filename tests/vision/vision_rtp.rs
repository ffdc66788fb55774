//! `diverlink run` with RTP: the BlueROV2's camera stream (H.264 over UDP, as BlueOS sends it) in, and the
//! annotated picture out to a ground station, through real GStreamer pipelines on the loopback. Needs
//! `bash scripts/setup-vision.sh`; skipped with a message where the GStreamer elements are missing, a
//! failure under DIVERLINK_REQUIRE_GSTREAMER=1.

use std::io::{BufRead, BufReader};
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use opencv::core::{Mat, Scalar};
use opencv::prelude::*;
use serde_json::Value;

use crate::vision_common::{assert_still_after, dry_run, neutral, unix_now, wall, write_drifting_video};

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
    let mut run = dry_run(format!("rtp:{port}"))
        .arg("--config")
        .arg(&config)
        .arg("--log")
        .arg(&log)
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
    assert_still_after(&commands, stall);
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

    let o = dry_run(&video)
        .arg("--stream-out")
        .arg(format!("rtp://127.0.0.1:{port}"))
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
