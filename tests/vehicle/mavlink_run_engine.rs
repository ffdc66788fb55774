//! `diverlink run` end to end with the real engine on the default bundle: a synthetic recording drives a
//! pymavlink vehicle on loopback (`tests/peers/vehicle.py`).
//!
//! Needs `DIVERLINK_PYTHON` (`source .venv/diverlink.env` after `bash scripts/setup.sh`).

use crate::peer;
use crate::run_common;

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
    let bundle = diverlink::default_bundle_dir();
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
    peer::assert_stopped_after(&mcs, wall, 0.050 + 0.020);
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

/// Log lines written so far; a line still being written is left out.
fn log_so_far(path: &Path) -> Vec<Value> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}

/// Wait (up to `secs`) until the log has an entry matching `what`; returns it.
fn wait_for(path: &Path, secs: f64, what: impl Fn(&Value) -> bool, child: &mut std::process::Child) -> Value {
    let end = std::time::Instant::now() + Duration::from_secs_f64(secs);
    loop {
        if let Some(e) = log_so_far(path).into_iter().find(|e| what(e)) {
            return e;
        }
        if std::time::Instant::now() > end || child.try_wait().expect("wait").is_some() {
            let _ = child.kill();
            panic!("no such log entry within {secs} s: {:?}", log_so_far(path));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn unix_now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_secs_f64()
}

/// A deployment file whose `[engine]` is `engine`.
fn write_deployment(path: &Path, engine: &diverlink::config::Config) {
    let mut t = toml::Table::new();
    t.insert("engine".into(), toml::Value::try_from(engine).unwrap());
    std::fs::write(path, toml::to_string(&t).unwrap()).expect("write config");
}

#[test]
fn a_threshold_edited_during_the_run_takes_effect_and_a_bad_edit_changes_nothing() {
    use diverlink::Gesture;
    use diverlink::config::Config;
    let bundle = diverlink::default_bundle_dir();
    let dir = tempfile::tempdir().expect("tmp");
    // STOP three times, with idle between: the first showing under a STOP hold no showing can reach, the
    // later ones after the edit back to the shipped hold.
    let clips = [
        (Gesture::None, 1, 60),
        (Gesture::Stop, 7, 90),
        (Gesture::None, 2, 60),
        (Gesture::Stop, 7, 90),
        (Gesture::None, 3, 60),
        (Gesture::Stop, 7, 90),
        (Gesture::None, 4, 60),
    ];
    let (source, segments) = synthetic_recording(dir.path(), &clips);
    let shipped = Config::for_bundle_dir(&bundle).expect("shipped config");
    let mut deaf = shipped.clone();
    let stop = deaf.policy.class.entry("STOP".into()).or_default();
    stop.hold = Some(1000);
    let config = dir.path().join("deploy.toml");
    write_deployment(&config, &deaf);
    let log = dir.path().join("run.jsonl");
    let mut child = std::process::Command::new(run_common::bin())
        .args([
            "run",
            "--dry-run",
            "--source",
            source.to_str().unwrap(),
            "--config",
        ])
        .arg(&config)
        .args([
            "--log",
            log.to_str().unwrap(),
            "--speed",
            "1",
            "--control-hz",
            "20",
        ])
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("start diverlink");
    wait_for(&log, 60.0, |e| e["kind"] == "start", &mut child);

    // An invalid edit: reported, naming the key; the running config stays.
    let mut bad = deaf.clone();
    bad.policy.class.get_mut("STOP").unwrap().hold = Some(0);
    write_deployment(&config, &bad);
    let rejected = wait_for(&log, 10.0, |e| e["kind"] == "config", &mut child);
    assert_eq!(rejected["applied"], false, "{rejected}");
    assert!(
        rejected["error"]
            .as_str()
            .unwrap()
            .contains("engine.policy.class.STOP.hold"),
        "{rejected}"
    );

    // Past the first STOP showing (nothing fired: the hold is out of reach), the shipped hold again.
    let first_stop = &segments[1];
    let after_first = first_stop.end as f64 / FPS + 0.5;
    wait_for(
        &log,
        120.0,
        |e| e["t"].as_f64().is_some_and(|t| t > after_first),
        &mut child,
    );
    let written = unix_now();
    write_deployment(&config, &shipped);
    let applied = wait_for(
        &log,
        10.0,
        |e| e["kind"] == "config" && e["applied"] == true,
        &mut child,
    );
    let out = child.wait_with_output().expect("run");
    assert!(out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("edit not applied") && stderr.contains("engine.policy.class.STOP.hold"),
        "{stderr}"
    );
    let took = applied["wall"].as_f64().unwrap() - written;
    assert!(took < 1.0, "the edit took {took:.3} s to apply");

    let t_applied = applied["t"].as_f64().unwrap();
    let entries = read_log(&log);
    let fired: Vec<f64> = entries
        .iter()
        .filter(|e| e["kind"] == "decision" && e["gesture"] == "STOP" && e["fired"] == true)
        .map(|e| e["t"].as_f64().unwrap())
        .collect();
    assert!(
        fired.iter().all(|t| *t > t_applied),
        "STOP fired at {fired:?} before the edit applied at {t_applied}"
    );
    let later = [&segments[3], &segments[5]];
    assert!(
        fired.iter().any(|t| later
            .iter()
            .any(|s| (s.start as f64..s.end as f64 + 15.0).contains(&(t * FPS)))),
        "the shipped hold never fired STOP on the later showings {later:?}: {fired:?}"
    );
}
