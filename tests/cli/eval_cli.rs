//! `diverlink eval` end to end on a tiny generated set: train per run, test, streams, figures,
//! predictions; then the bundle protocol on the built-in synthetic set with the bundle just trained.

use std::path::Path;
use std::process::Command;

use diverlink::Gesture;
use diverlink::synth::{self, SynthOptions};
use serde_json::Value;

fn diverlink(args: &[&str]) -> std::process::Output {
    let out = Command::new(env!("CARGO_BIN_EXE_diverlink"))
        .args(args)
        .output()
        .expect("run diverlink");
    assert!(
        out.status.success(),
        "diverlink {args:?} failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn is_png(p: &Path) -> bool {
    std::fs::read(p)
        .map(|b| b.starts_with(b"\x89PNG\r\n\x1a\n") && b.len() > 1000)
        .unwrap_or(false)
}

#[test]
fn eval_trains_tests_and_reports() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let opts = SynthOptions {
        seed: 11,
        // Five clips per class on the training side (one of the two divers): the fewest train accepts.
        clips_per_class: 10,
        divers: 2,
        streams: 1,
        stream_secs: (10.0, 11.0),
        ..SynthOptions::default()
    };
    synth::generate(&data, &opts).unwrap();
    // A coarse stride keeps the debug-build stream pass short; the scoring is the same.
    let default = diverlink(&["config", "--print-default"]);
    let toml = String::from_utf8(default.stdout)
        .unwrap()
        .replacen("stride = 1", "stride = 10", 1);
    assert!(toml.contains("stride = 10"));
    let config = tmp.path().join("engine.toml");
    std::fs::write(&config, toml).unwrap();

    let out = tmp.path().join("report");
    let preds = tmp.path().join("predictions.jsonl");
    let hands = data.join("hands");
    let stdout = diverlink(&[
        "eval",
        "--data",
        hands.to_str().unwrap(),
        "--runs",
        "1",
        "--epochs",
        "1",
        "--mlp-epochs",
        "1",
        "--preset",
        "authors-demo",
        "--config",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--predictions",
        preds.to_str().unwrap(),
        "--quiet",
    ])
    .stdout;
    let text = String::from_utf8_lossy(&stdout);
    assert!(
        text.contains("Fused engine") && text.contains("ST-TR alone") && text.contains("LSTM"),
        "{text}"
    );

    let v: Value = serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(v["runs"], 1);
    assert!(
        v["split"].as_str().unwrap().starts_with("grouped"),
        "synth writes a manifest: {}",
        v["split"]
    );
    // The training side is one diver: validation cannot be grouped, and the report says so.
    let notes: Vec<&str> = v["notes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n.as_str().unwrap())
        .collect();
    assert!(
        notes
            .iter()
            .any(|n| n.starts_with("run 0 training: validation not grouped: manifest.csv names 1 diver")),
        "{notes:?}"
    );
    assert!(
        notes
            .iter()
            .any(|n| n.starts_with("run 0 training data: every clip is from one diver")),
        "{notes:?}"
    );
    assert_eq!(v["streams"]["recordings"], 1);
    assert!(
        v["streams"]["levenshtein_accuracy"].is_number(),
        "{}",
        v["streams"]
    );
    assert!(v["streams"]["events"].as_u64().unwrap() >= 1);
    // How far to trust it: run 0's bundle on synthetic families its data (the classic ones) did not have.
    let check = &v["family_check"];
    assert!(
        check["families"].as_str().unwrap().starts_with("perf=b/")
            && (0.0..=1.0).contains(&check["fused"].as_f64().unwrap())
            && check["clips"].as_u64().unwrap() == 88
            && check["shared_with_training"].as_array().unwrap().is_empty(),
        "{check}"
    );
    assert!(text.contains("how far to trust it"), "{text}");
    for key in ["false_commands_per_min", "flicker_per_min", "none_share"] {
        assert!(v["streams"][key].is_number(), "{key}: {}", v["streams"][key]);
    }
    // Every clip's predictions recompute the reported accuracy.
    let lines: Vec<Value> = std::fs::read_to_string(&preds)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len() as u64, v["test_clips"].as_u64().unwrap());
    for model in ["sttr", "mlp", "lstm", "fused"] {
        let right = lines
            .iter()
            .filter(|l| l["truth"] == l["predicted"][model])
            .count();
        let acc = v["models"][model]["accuracy"]["mean"].as_f64().unwrap();
        assert!((acc - right as f64 / lines.len() as f64).abs() < 1e-12, "{model}");
        assert!(is_png(&out.join(format!("confusion_{model}.png"))), "{model} PNG");
        for g in Gesture::SDG11 {
            assert!(v["models"][model]["per_class"][g.name()]["recall"].is_number());
        }
    }
    assert!(
        std::fs::read_to_string(out.join("report.md"))
            .unwrap()
            .contains("confusion_fused.png")
    );

    // The bundle protocol without --data: the synthetic set, here with the bundle run 0 just trained.
    let bundle = out.join("runs").join("run-0");
    let out2 = tmp.path().join("report2");
    let stdout = diverlink(&[
        "eval",
        "--bundle",
        bundle.to_str().unwrap(),
        "--config",
        config.to_str().unwrap(),
        "--synth-clips-per-class",
        "1",
        "--synth-streams",
        "0",
        "--no-family-check",
        "--out",
        out2.to_str().unwrap(),
        "--quiet",
    ])
    .stdout;
    let text = String::from_utf8_lossy(&stdout);
    assert!(text.contains("synthetic"), "{text}");
    let v: Value = serde_json::from_str(&std::fs::read_to_string(out2.join("report.json")).unwrap()).unwrap();
    assert_eq!(v["test_clips"], 11);
    assert!(v["streams"].is_null());
    assert!(v["family_check"].is_null());
    assert!(
        v["notes"]
            .as_array()
            .unwrap()
            .iter()
            .any(|n| n.as_str().unwrap().contains("synthetic"))
    );
}

#[test]
fn one_diver_is_split_stratified_and_the_report_says_so() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let opts = SynthOptions {
        seed: 12,
        clips_per_class: 7,
        divers: 1,
        streams: 0,
        ..SynthOptions::default()
    };
    synth::generate(&data, &opts).unwrap();
    let out = tmp.path().join("report");
    diverlink(&[
        "eval",
        "--data",
        data.join("hands").to_str().unwrap(),
        "--runs",
        "1",
        "--epochs",
        "1",
        "--mlp-epochs",
        "1",
        "--preset",
        "authors-demo",
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    let v: Value = serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    // A grouped split of one diver would put every clip on one side and test nothing.
    assert!(
        v["split"].as_str().unwrap().starts_with("stratified"),
        "{}",
        v["split"]
    );
    assert_eq!(v["test_clips"], 11);
    assert!(
        v["notes"]
            .as_array()
            .unwrap()
            .iter()
            .any(|n| n.as_str().unwrap().starts_with("manifest.csv names one diver")),
        "{}",
        v["notes"]
    );
}

#[test]
fn eval_names_a_missing_data_root() {
    let out = Command::new(env!("CARGO_BIN_EXE_diverlink"))
        .args(["eval", "--data", "/nonexistent/sdg11", "--runs", "1", "--quiet"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/nonexistent/sdg11"), "{err}");
}
