//! `diverlink tune` end to end: fit a config for the default bundle on a tiny generated validation set,
//! then check the file is a valid engine config that says what it was tuned on.

use std::path::Path;
use std::process::{Command, Output};

use diverlink::config::Config;
use diverlink::synth::{self, SynthOptions};

fn tune(data: &Path, out: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_diverlink"))
        .args([
            "tune",
            "--data",
            data.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .expect("run diverlink tune")
}

#[test]
fn tune_writes_a_valid_config_with_its_provenance() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let opts = SynthOptions {
        seed: 23,
        clips_per_class: 8,
        divers: 2,
        streams: 1,
        stream_secs: (20.0, 21.0),
        ..SynthOptions::default()
    };
    synth::generate(&data, &opts).unwrap();
    let out = tmp.path().join("tuned.toml");
    let holistic = data.join("holistic");
    let run = tune(&holistic, &out);
    assert!(
        run.status.success(),
        "tune failed:\n{}\n{}",
        String::from_utf8_lossy(&run.stdout),
        String::from_utf8_lossy(&run.stderr)
    );
    let text = std::fs::read_to_string(&out).unwrap();
    // The comment block names the data it was fitted on; the body loads and validates as a config.
    assert!(
        !text.contains("tuned on: 0 validation clips"),
        "tuned on nothing:\n{text}"
    );
    let header: Vec<&str> = text
        .lines()
        .take_while(|l| l.starts_with('#') || l.is_empty())
        .collect();
    assert!(!header.is_empty(), "no provenance comment block:\n{text}");
    assert!(
        header.iter().any(|l| l.contains("holistic")),
        "the data path is not named:\n{}",
        header.join("\n")
    );
    let config =
        Config::from_file(&out).unwrap_or_else(|e| panic!("tuned config does not load: {e}\n{text}"));
    config.validate().unwrap();
}

#[test]
fn tune_refuses_an_empty_validation_split_and_writes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let opts = SynthOptions {
        seed: 23,
        clips_per_class: 1,
        divers: 1,
        streams: 0,
        ..SynthOptions::default()
    };
    synth::generate(&data, &opts).unwrap();
    let out = tmp.path().join("tuned.toml");
    let run = tune(&data.join("holistic"), &out);
    assert!(
        !run.status.success(),
        "tune succeeded on an empty validation split"
    );
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(stderr.contains("validation split is empty"), "{stderr}");
    assert!(!out.exists(), "a config was written although nothing was tuned");
}

/// Every validation recording is scored from its own clock at 0. Scoring the same recording twice must
/// give exactly twice the events and detections of scoring it once: a decider carried over from one
/// recording to the next would keep its refractory clocks and block the second copy's gestures.
#[test]
fn tune_scores_each_recording_on_its_own_clock() {
    use diverlink::default_bundle_dir;
    use diverlink::eval::tune::{TuneOptions, tune};
    use diverlink::keypoints::Layout;
    use diverlink::recognisers::Bundle;

    let bundle = Bundle::load(&default_bundle_dir()).unwrap();
    let opts = SynthOptions {
        seed: 29,
        clips_per_class: 1,
        divers: 1,
        streams: 1,
        stream_secs: (40.0, 41.0),
        ..SynthOptions::default()
    };
    let clips = synth::clips(&opts, Layout::Holistic);
    let recs = synth::recordings(&opts, Layout::Holistic);
    let clip_refs: Vec<_> = clips.iter().collect();
    let base = Config::default();
    let mut engine = diverlink::engine::Engine::new(&bundle, base.clone()).unwrap();
    let once = tune(
        &mut engine,
        &base,
        &clip_refs,
        &[&recs[0]],
        &TuneOptions::default(),
        |_| (),
    )
    .unwrap();
    let twice = tune(
        &mut engine,
        &base,
        &clip_refs,
        &[&recs[0], &recs[0]],
        &TuneOptions::default(),
        |_| (),
    )
    .unwrap();
    assert!(
        once.streams.detected > 0,
        "nothing detected once: {:?}",
        once.streams
    );
    assert_eq!(twice.streams.events, 2 * once.streams.events);
    assert_eq!(
        twice.streams.detected,
        2 * once.streams.detected,
        "once {:?}\ntwice {:?}",
        once.streams,
        twice.streams
    );
    assert_eq!(twice.config, once.config);
}
