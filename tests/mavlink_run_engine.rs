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
use run_common::{FPS, assert_in_range, logged_sticks, read_log, run, text};
use serde_json::Value;

/// Seed of the synthetic recording. The generator is a pure function of the seed, the class and the
/// clip's sequence number, so the recording below is the same on every run and machine.
const SEED: u64 = 11;

/// The recording: idle, STOP, idle (clean detections). STOP clip 7 of seed 11 is one the committed
/// default bundle with its engine.toml decides as STOP (checked with `diverlink synth --seed 11
/// --degrade clean --clip-len 90` then `diverlink run --dry-run --log` on `holistic/STOP/7`); 90 frames
/// hold the sign for 3 s so the decision does not hinge on the last frames of a 2 s clip.
const CLIPS: [(diverlink::Gesture, usize, usize); 3] = [
    (diverlink::Gesture::None, 1, 60),
    (diverlink::Gesture::Stop, 7, 90),
    (diverlink::Gesture::None, 2, 60),
];

/// A synthetic recording in the SDG11 stream layout: the synth generator's clips `(gesture, seq, frames)`
/// back to back (clean detections), with the ground-truth CSV.
fn synthetic_recording(
    dir: &Path,
    clips: &[(diverlink::Gesture, usize, usize)],
) -> (PathBuf, Vec<diverlink::sdg11::Segment>) {
    use diverlink::sdg11::{Recording, Segment};
    use diverlink::synth::{Degrade, SynthOptions, clip_frames};
    let (mut frames, mut segments) = (Vec::new(), Vec::new());
    for &(g, seq, len) in clips {
        let opts = SynthOptions {
            seed: SEED,
            degrade: Degrade::Clean,
            clip_len: len,
            ..SynthOptions::default()
        };
        let clip = clip_frames(&opts, g, seq, Layout::Holistic);
        segments.push(Segment {
            start: frames.len(),
            end: frames.len() + clip.len(),
            label: g,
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
    let (source, segments) = synthetic_recording(dir.path(), &CLIPS);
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
    assert_eq!(t.commands(), vec![(400, 1, 0), (176, 1, 2), (400, 0, 0)]);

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
    let logged = logged_sticks(&entries);
    let mcs = t.gcs("MANUAL_CONTROL");
    let mut at = 0;
    for r in &mcs {
        let v = r.sticks();
        if r.is_neutral() {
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

    // The recording's gesture: the engine must fire STOP while the diver signs it, and the vehicle must be
    // neutral within one control period (20 Hz: 50 ms, plus 20 ms for scheduling and loopback) and stay
    // neutral: Stopped is left only by an operator restart, which this run never sends.
    let gt = &segments[1];
    assert_eq!(gt.label, Gesture::Stop);
    let first = decisions
        .iter()
        .find(|d| d["gesture"] == "STOP" && d["fired"] == true)
        .unwrap_or_else(|| panic!("the engine never fired STOP on the STOP clip {gt:?}: {decisions:?}"));
    let frame = first["t"].as_f64().unwrap() * FPS;
    assert!(
        (gt.start as f64..gt.end as f64).contains(&frame),
        "STOP fired at frame {frame}, outside the segment where the diver signs it ({gt:?})"
    );
    let stopped = entries
        .iter()
        .find(|e| e["kind"] == "transition" && e["to"] == "Stopped")
        .expect("STOP fired but the mission never went to Stopped");
    assert_eq!(stopped["reason"], "STOP gesture", "{stopped}");
    let wall = first["wall"].as_f64().expect("decision wall time");
    let after = mcs
        .iter()
        .find(|r| r.t >= wall)
        .expect("no MANUAL_CONTROL after STOP");
    assert!(
        after.is_neutral() && after.t - wall <= 0.050 + 0.020,
        "{after:?} {:.3} s after STOP",
        after.t - wall
    );
    let moving: Vec<_> = mcs.iter().filter(|r| r.t >= wall && !r.is_neutral()).collect();
    assert!(moving.is_empty(), "motion after STOP: {moving:?}");
    let t_stop = first["t"].as_f64().unwrap();
    let logged_motion: Vec<&Value> = entries
        .iter()
        .filter(|e| e["kind"] == "command" && e["t"].as_f64().unwrap() >= t_stop)
        .filter(|e| e["sticks"] != serde_json::json!({"x": 0, "y": 0, "z": 500, "r": 0}))
        .collect();
    assert!(
        logged_motion.is_empty(),
        "commanded motion after STOP: {logged_motion:?}"
    );
    // The stream ends: the engine stalls, the mission fails safe, the vehicle is left neutral.
    let end = entries.last().unwrap();
    assert_eq!(end["reason"], "finished");
    let last = mcs.last().unwrap();
    assert!(last.is_neutral(), "{last:?}");
}
