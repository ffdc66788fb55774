//! `diverlink run` end to end with the real engine on the default bundle: a synthetic recording drives a
//! pymavlink vehicle on loopback (`tests/peers/vehicle.py`).
//!
//! Needs `DIVERLINK_PYTHON` (`source .venv/diverlink.env` after `bash scripts/setup.sh`).

#[path = "peers/peer.rs"]
mod peer;
mod run_common;

use std::path::{Path, PathBuf};
use std::time::Duration;

use diverlink::keypoints::Layout;
use peer::Peer;
use run_common::{FPS, assert_in_range, commands, is_neutral, read_log, run, text};
use serde_json::Value;

/// A synthetic recording in the SDG11 stream layout: the synth generator's clips of `gestures` back to
/// back (clean detections), with the ground-truth CSV.
fn synthetic_recording(
    dir: &Path,
    gestures: &[diverlink::Gesture],
) -> (PathBuf, Vec<diverlink::sdg11::Segment>) {
    use diverlink::sdg11::{Recording, Segment};
    use diverlink::synth::{Degrade, SynthOptions, clip_frames};
    let opts = SynthOptions {
        seed: 5,
        degrade: Degrade::Clean,
        ..SynthOptions::default()
    };
    let (mut frames, mut segments) = (Vec::new(), Vec::new());
    for (seq, g) in gestures.iter().enumerate() {
        let clip = clip_frames(&opts, *g, seq, Layout::Holistic);
        segments.push(Segment {
            start: frames.len(),
            end: frames.len() + clip.len(),
            label: *g,
        });
        frames.extend(clip);
    }
    let rec = Recording {
        name: "synthetic".into(),
        frames,
        fps: FPS,
        segments: segments.clone(),
    };
    let streams = dir.join("streams");
    diverlink::sdg11::write::write_recording(&streams, &rec).expect("write recording");
    (streams.join("synthetic.npy"), segments)
}

#[test]
fn the_engine_drives_the_vehicle_from_a_synthetic_recording() {
    use diverlink::Gesture;
    let bundle = diverlink::recognisers::default_bundle_dir();
    assert!(
        bundle.join("bundle.json").is_file(),
        "the default bundle {} is missing: this test runs the real engine on it",
        bundle.display()
    );
    let dir = tempfile::tempdir().expect("tmp");
    let (source, segments) = synthetic_recording(dir.path(), &[Gesture::None, Gesture::Stop, Gesture::None]);
    let log = dir.path().join("run.jsonl");
    let peer = Peer::start(&["--vehicle", "--duration", "150"]);
    let addr = format!("udpout:127.0.0.1:{}", peer.port);
    // The engine is slow in a debug build; the replay then runs as fast as it can (mission time is
    // recording time either way) and the link keeps its own wall-clock rate.
    let out = run(
        &[
            "--source",
            source.to_str().unwrap(),
            "--mavlink",
            &addr,
            "--speed",
            "4",
            "--control-hz",
            "20",
            "--log",
            log.to_str().unwrap(),
        ],
        Duration::from_secs(140),
    );
    let t = peer.finish();
    assert!(out.status.success(), "{}", text(&out));
    assert_in_range(&t);
    assert_eq!(commands(&t), vec![(400, 1, 0), (176, 1, 2), (400, 0, 0)]);

    let entries = read_log(&log);
    let start = entries
        .iter()
        .find(|e| e["kind"] == "start")
        .expect("start entry");
    assert!(
        start["decisions"]
            .as_str()
            .unwrap()
            .starts_with("engine on bundle"),
        "{start}"
    );
    assert_eq!(start["segments"].as_array().unwrap().len(), segments.len());
    let decisions: Vec<&Value> = entries.iter().filter(|e| e["kind"] == "decision").collect();
    assert!(!decisions.is_empty(), "the engine decided nothing");
    assert!(
        decisions
            .iter()
            .filter(|d| d["stalled"] == false)
            .all(|d| d["detail"]["sttr"].is_array())
    );
    let to: Vec<&str> = entries
        .iter()
        .filter(|e| e["kind"] == "transition")
        .filter_map(|e| e["to"].as_str())
        .collect();
    assert_eq!(
        to.first(),
        Some(&"Search"),
        "the first engine decision makes the stream live: {to:?}"
    );

    // What pymavlink decoded is what the log says was commanded, in the same order.
    let logged: Vec<(i64, i64, i64, i64)> = entries
        .iter()
        .filter(|e| e["kind"] == "command")
        .map(|e| {
            let s = &e["sticks"];
            let g = |k: &str| s[k].as_i64().unwrap();
            (g("x"), g("y"), g("z"), g("r"))
        })
        .collect();
    let mcs = t.gcs("MANUAL_CONTROL");
    let mut at = 0;
    for r in &mcs {
        let v = (r.int("x"), r.int("y"), r.int("z"), r.int("r"));
        if v == (0, 0, 500, 0) {
            // Neutral may also be the link's own: before the run, or its fail-safe when a slow engine
            // step (debug build, busy machine) leaves the command older than command_timeout.
            continue;
        }
        at += logged[at..]
            .iter()
            .position(|l| *l == v)
            .unwrap_or_else(|| panic!("{v:?} sent out of order"));
    }
    assert!(mcs.iter().any(|r| r.int("r") > 0), "Search never turned");

    // The recording's gesture: a STOP the engine fires must stop the vehicle within one control period.
    let stops: Vec<&&Value> = decisions.iter().filter(|d| d["gesture"] == "STOP").collect();
    if let Some(first) = stops.first() {
        let wall = entries
            .iter()
            .find(|e| e["kind"] == "command" && e["state"] == "Stopped")
            .and_then(|e| e["wall"].as_f64())
            .expect("STOP decided but the mission never commanded from Stopped");
        let after = mcs.iter().find(|r| r.t >= wall).expect("a message after STOP");
        assert!(
            is_neutral(after) && after.t - wall <= 0.070,
            "{after:?} {:.3} s after STOP",
            after.t - wall
        );
        let gt = &segments[1];
        let frame = first["t"].as_f64().unwrap() * FPS;
        assert!(
            frame >= gt.start as f64,
            "STOP decided at frame {frame} before the diver signed it ({gt:?})"
        );
    } else {
        eprintln!("note: the default bundle did not decide STOP on the synthetic STOP clip ({segments:?})");
    }
    // The stream ends: the engine stalls, the mission fails safe, the vehicle is left neutral.
    let end = entries.last().unwrap();
    assert_eq!(end["reason"], "finished");
    let last = mcs.last().unwrap();
    assert!(is_neutral(last), "{last:?}");
}
