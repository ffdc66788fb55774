//! `diverlink run` on a video source end to end: a short MP4 made from a parity photograph goes through
//! the MediaPipe extractor, the engine and a dry-run mission, and comes back as an annotated MP4. Needs
//! `bash scripts/setup-vision.sh`.
#![cfg(feature = "video")]

mod vision_common;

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
                "{name}: {} {:.2} at {} s (ST-TR {}, MLP {})",
                d["gesture"], d["confidence"], d["t"], d["detail"]["sttr"], d["detail"]["mlp"]
            ));
        }
    }
    assert!(
        fired.is_empty(),
        "commands fired with no one signalling:\n{}",
        fired.join("\n")
    );
}
