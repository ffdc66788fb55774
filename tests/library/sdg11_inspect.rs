//! `diverlink inspect` end to end, on the committed fixture and on temporary trees.

use crate::sdg11_common;

use std::path::Path;
use std::process::{Command, Output};

use diverlink::keypoints::Layout;
use diverlink::sdg11::write::write_recording;
use diverlink::sdg11::{Recording, Segment};
use sdg11_common::*;

fn inspect(dir: &Path, extra: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_diverlink"))
        .arg("inspect")
        .arg(dir)
        .args(extra)
        .output()
        .expect("run diverlink")
}

fn json(out: &Output) -> serde_json::Value {
    serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&out.stdout)))
}

#[test]
fn strict_fails_with_the_reason() {
    let out = inspect(&fixture_root().join("holistic"), &[]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("YOU/1/4.npy: truncated"), "{err}");
    let out = inspect(&fixture_root().join("holistic"), &["--json"]);
    assert_eq!(out.status.code(), Some(1));
    assert_eq!(json(&out)["error"]["path"], "YOU/1/4.npy");
}

#[test]
fn lenient_json_summary_of_the_fixture() {
    let out = inspect(&fixture_root().join("holistic"), &["--json", "--lenient"]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let j = json(&out);
    assert_eq!(j["feature_size"], 225);
    assert_eq!(j["filled_gaps"], 1);
    let ascend = &j["classes"]["ASCEND"];
    assert_eq!(ascend["clips"], 1);
    assert_eq!(ascend["frames"], 60);
    // Hands are zero-filled in 15 of 60 frames.
    assert_eq!(ascend["coverage"]["left_hand"], 0.75);
    assert_eq!(ascend["coverage"]["right_hand"], 0.75);
    assert_eq!(ascend["coverage"]["pose"], 1.0);
    assert_eq!(j["classes"]["STOP"]["coverage"]["left_hand"], 0.0);
    assert_eq!(j["classes"]["LEFT"]["source_frames_per_clip"]["max"], 30);
    assert!(j["classes"].get("YOU").is_none());
    let rejected = j["rejected"].as_array().unwrap();
    assert_eq!(rejected.len(), 1);
    assert_eq!(rejected[0]["path"], "YOU/1/4.npy");
    assert!(rejected[0]["reason"].as_str().unwrap().starts_with("truncated"));
}

#[test]
fn human_table_lists_classes_streams_and_rejections() {
    let tmp = tempfile::tempdir().unwrap();
    write_class(tmp.path(), "ASCEND", 2, 60, Layout::Holistic);
    write_class(tmp.path(), "FOLLOW ME", 1, 60, Layout::Holistic);
    write_bytes(&tmp.path().join("FOLLOW ME/2/0.npy"), b"");
    let rec = Recording {
        name: "dive1".into(),
        frames: (0..90).map(frame).collect(),
        fps: 30.0,
        segments: vec![Segment {
            start: 10,
            end: 70,
            label: diverlink::Gesture::Stop,
        }],
    };
    write_recording(&tmp.path().join("streams"), &rec).unwrap();
    let out = inspect(tmp.path(), &["--lenient"]);
    assert_eq!(out.status.code(), Some(0));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("FOLLOW_ME"), "{text}");
    assert!(text.contains("dive1") && text.contains("3.0"), "{text}");
    assert!(text.contains("FOLLOW ME/2/0.npy: empty file"), "{text}");
    let j = json(&inspect(tmp.path(), &["--lenient", "--json"]));
    assert_eq!(j["streams"][0]["frames"], 90);
    assert_eq!(j["streams"][0]["gestures"], 1);
}

#[test]
fn unknown_class_folder() {
    let tmp = tempfile::tempdir().unwrap();
    write_class(tmp.path(), "ASCEND", 1, 60, Layout::Holistic);
    write_class(tmp.path(), "WAVE", 1, 60, Layout::Holistic);
    let out = inspect(tmp.path(), &[]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("WAVE") && err.contains("known names: ASCEND"),
        "{err}"
    );
    let out = inspect(tmp.path(), &["--skip-unknown", "--json"]);
    assert_eq!(out.status.code(), Some(0));
    let j = json(&out);
    assert_eq!(j["clips"], 1);
    assert!(
        j["warnings"]
            .as_array()
            .unwrap()
            .iter()
            .any(|w| w.as_str().unwrap().contains("WAVE"))
    );
}
