//! Real people who are not signalling, under the camera motion an ROV's camera has (pan, zoom, roll,
//! orbit, shake): videos made from the photographs `scripts/setup-vision.sh` extracts go through
//! `diverlink run --dry-run --log` with the shipped bundle, and no command may fire.

use std::path::Path;

use opencv::core::Mat;
use opencv::prelude::*;
use serde_json::Value;

use crate::vision_common::{dry_run, model_dir};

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
        let o = dry_run(&video)
            .arg("--log")
            .arg(&log)
            .args(["--speed", "1000"])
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
