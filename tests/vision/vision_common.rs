//! Shared helpers for the vision tests: the converted models and the parity photographs, both made by
//! scripts/setup-vision.sh. Missing pieces fail the test with instructions; they never skip it.

use std::path::{Path, PathBuf};

use diverlink::vision::{AnnotatedWriter, default_model_dir};
use opencv::core::{Mat, Rect, Size};
use opencv::prelude::*;
use serde_json::Value;

pub fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/vision")
}

/// The model folder, after checking that every converted model is there.
pub fn model_dir() -> PathBuf {
    let dir = default_model_dir();
    let missing: Vec<String> = [
        "pose_detection",
        "pose_landmark_full",
        "palm_detection_full",
        "hand_landmark_full",
        "hand_recrop",
    ]
    .iter()
    .map(|m| dir.join(format!("{m}.onnx")))
    .filter(|p| !p.is_file())
    .map(|p| p.display().to_string())
    .collect();
    assert!(
        missing.is_empty(),
        "converted MediaPipe models are missing ({}); run `bash scripts/setup-vision.sh` first",
        missing.join(", ")
    );
    assert!(
        std::env::var_os("ORT_DYLIB_PATH").is_some(),
        "ORT_DYLIB_PATH is not set; run `bash scripts/setup.sh && source .venv/diverlink.env`"
    );
    dir
}

pub fn read_json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// A parity image (BGR), cropped as images.json says.
pub fn load_image(name: &str) -> Mat {
    let spec = read_json(&fixtures().join("images.json"));
    let item = spec["images"]
        .as_array()
        .and_then(|a| a.iter().find(|i| i["name"] == name))
        .unwrap_or_else(|| panic!("{name} is not in images.json"));
    let source = item["source"].as_str().expect("source");
    let path = model_dir().join("images").join(source);
    assert!(
        path.is_file(),
        "{} is missing; run `bash scripts/setup-vision.sh` first",
        path.display()
    );
    let img = opencv::imgcodecs::imread(
        path.to_str().expect("utf-8 path"),
        opencv::imgcodecs::IMREAD_COLOR,
    )
    .expect("imread");
    assert!(!img.empty(), "{} could not be decoded", path.display());
    match item["crop"].as_array() {
        Some(c) => {
            let v: Vec<i32> = c.iter().map(|x| x.as_i64().expect("crop value") as i32).collect();
            Mat::roi(&img, Rect::new(v[0], v[1], v[2], v[3]))
                .expect("crop")
                .try_clone()
                .expect("clone")
        }
        None => img,
    }
}

/// Write `frames` frames of the `bus_man` photograph drifting a pixel per frame (so the extractor
/// tracks rather than re-detects) as a 30 fps video; returns its (width, height).
#[allow(dead_code)] // not every test binary that includes this module writes videos
pub fn write_drifting_video(path: &Path, frames: usize) -> (i32, i32) {
    let img = load_image("bus_man");
    let (w, h) = (img.cols() / 2 * 2, img.rows() / 2 * 2);
    let mut writer = AnnotatedWriter::create(path, 30.0, w, h).expect("writer");
    for i in 0..frames {
        let m = Mat::from_slice_2d(&[[1.0f64, 0.0, i as f64], [0.0, 1.0, 0.0]]).expect("matrix");
        let mut shifted = Mat::default();
        opencv::imgproc::warp_affine(
            &img,
            &mut shifted,
            &m,
            Size::new(w, h),
            opencv::imgproc::INTER_LINEAR,
            opencv::core::BORDER_REPLICATE,
            opencv::core::Scalar::default(),
        )
        .expect("warp");
        writer.write(&shifted).expect("write");
    }
    assert_eq!(writer.finish().expect("finish"), frames as u64);
    (w, h)
}

/// Seconds since the Unix epoch, as the run journal stamps its lines.
pub fn unix_now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

/// `diverlink run` on `source` as the tests here run it: a dry run (no vehicle link, nothing armed) with
/// the converted models, ending with the last frame. Callers add what they check (log, config, outputs).
pub fn dry_run(source: impl AsRef<std::ffi::OsStr>) -> std::process::Command {
    let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_diverlink"));
    c.arg("run")
        .arg("--source")
        .arg(source)
        .arg("--models")
        .arg(model_dir())
        .args(["--dry-run", "--no-arm", "--linger", "0"])
        .stdin(std::process::Stdio::null());
    c
}

/// The wall-clock time of a `diverlink run --log` line.
pub fn wall(line: &Value) -> f64 {
    line["wall"].as_f64().expect("wall")
}

/// Whether a logged command is neutral: every stick centred, the throttle at its middle.
pub fn neutral(command: &Value) -> bool {
    let s = &command["sticks"];
    s["x"] == 0 && s["y"] == 0 && s["z"] == 500 && s["r"] == 0
}

/// No logged command after the stall moves the vehicle.
pub fn assert_still_after(commands: &[&Value], stall: &Value) {
    assert!(
        commands
            .iter()
            .filter(|c| wall(c) > wall(stall))
            .all(|c| neutral(c)),
        "motion after the stall: {commands:?}"
    );
}
