//! examples/decide.c, compiled with the system's C compiler against include/diverlink.h and the cdylib,
//! gives the Rust engine's decisions on the same frames, and reports a bad frame with the library's
//! error code and message.

use std::path::{Path, PathBuf};
use std::process::Command;

use diverlink::config::Config;
use diverlink::default_bundle_dir;
use diverlink::engine::{Decision, Engine};
use diverlink::keypoints::{FrameError, Part};
use diverlink::recognisers::Bundle;
use diverlink::synth::{SynthOptions, synth_recording};
use serde_json::Value;

const FPS: f64 = 30.0;
/// Enough for several decision steps and at least one fired command, short enough for a debug build.
const FRAMES: usize = 450;

/// The directory holding this crate's cdylib: target/<profile>/deps beside this test (where cargo leaves
/// it for tests), else target/<profile>/ (after `cargo build`).
fn library_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test binary path");
    let deps = exe.parent().expect("target/<profile>/deps").to_path_buf();
    match deps.join("libdiverlink_c.so").exists() {
        true => deps,
        false => deps.parent().expect("target/<profile>").to_path_buf(),
    }
}

fn compile(out: &Path) {
    let crate_dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let lib = library_dir();
    assert!(
        lib.join("libdiverlink_c.so").exists(),
        "no libdiverlink_c.so in {}",
        lib.display()
    );
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".to_string());
    let status = Command::new(&cc)
        .args(["-std=c11", "-Wall", "-Wextra", "-Werror", "-o"])
        .arg(out)
        .arg(crate_dir.join("examples/decide.c"))
        .arg("-I")
        .arg(crate_dir.join("include"))
        .arg("-L")
        .arg(&lib)
        .arg(format!("-Wl,-rpath,{}", lib.display()))
        .arg("-ldiverlink_c")
        .status()
        .unwrap_or_else(|e| panic!("running {cc}: {e}"));
    assert!(status.success(), "{cc} failed on examples/decide.c");
}

fn close(a: f64, b: &Value, what: &str) {
    let b = b.as_f64().unwrap_or_else(|| panic!("{what}: not a number: {b}"));
    assert!((a - b).abs() <= 1e-6, "{what}: Rust {a}, C {b}");
}

fn same(rust: &Decision, c: &Value) {
    assert_eq!(c["gesture"], rust.gesture.name(), "gesture at t={}", rust.t);
    close(rust.confidence as f64, &c["confidence"], "confidence");
    close(rust.t, &c["t"], "t");
    assert_eq!(c["sttr"][0], rust.sttr.0.name());
    close(rust.sttr.1 as f64, &c["sttr"][1], "sttr probability");
    assert_eq!(c["mlp"][0], rust.mlp.0.name());
    close(rust.mlp.1 as f64, &c["mlp"][1], "mlp probability");
    close(rust.weights.0 as f64, &c["weights"][0], "sttr weight");
    close(rust.weights.1 as f64, &c["weights"][1], "mlp weight");
    assert_eq!(c["frames"][0], rust.frames.start);
    assert_eq!(c["frames"][1], rust.frames.end);
    assert_eq!(c["fired"], rust.fired);
    assert_eq!(c["stalled"], rust.stalled);
}

#[test]
fn c_program_decides_as_the_rust_engine() {
    let dir = tempfile::tempdir().expect("temp dir");
    let exe = dir.path().join("decide");
    compile(&exe);

    let bundle = Bundle::load(&default_bundle_dir()).expect("default bundle");
    let layout = bundle.layout();
    let recording = synth_recording(&SynthOptions::default(), 0);
    let frames = &recording.frames(layout)[..FRAMES];
    let (mut values, mut presence) = (Vec::new(), Vec::new());
    for f in frames {
        values.extend(f.values().iter().flat_map(|v| v.to_le_bytes()));
        presence.extend(Part::ALL.map(|p| f.is_present(p) as u8));
    }
    std::fs::write(dir.path().join("frames.f32"), values).expect("write frames");
    std::fs::write(dir.path().join("presence.u8"), presence).expect("write presence");

    let mut engine = Engine::new(&bundle, Config::for_bundle(&bundle).expect("config")).expect("engine");
    let mut expected = Vec::new();
    for (i, f) in frames.iter().enumerate() {
        if let Some(d) = engine.push(f, i as f64 / FPS).expect("push") {
            expected.push(d);
        }
    }
    assert!(
        expected.iter().any(|d| d.fired),
        "the recording should fire a command"
    );

    // `cargo test` puts target/<profile> on LD_LIBRARY_PATH, ahead of the program's own run path, and
    // the copy of the library there is only refreshed by `cargo build`: name the one just linked.
    let output = Command::new(&exe)
        .env("LD_LIBRARY_PATH", library_dir())
        .current_dir(dir.path())
        .args([
            "-",
            "frames.f32",
            "presence.u8",
            &layout.len().to_string(),
            &FPS.to_string(),
        ])
        .output()
        .expect("run decide");
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "decide failed: {}\n{stdout}",
        String::from_utf8_lossy(&output.stderr)
    );
    let lines: Vec<Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect();
    let (error, decisions) = lines.split_last().expect("output");
    assert_eq!(decisions.len(), expected.len(), "decision count");
    for (rust, c) in expected.iter().zip(decisions) {
        same(rust, c);
    }
    // DL_FRAME = 4, with the Rust error's message; `decided` reset to false.
    assert_eq!(error["error"], 4);
    assert_eq!(error["decided"], false);
    assert_eq!(error["message"], FrameError::Length(100).to_string());
}
