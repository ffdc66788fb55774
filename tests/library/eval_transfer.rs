//! The transfer protocol end to end at a tiny size: it trains on the training families, tests on
//! held-out ones, and its report names which families were held out and which were trained on.

use std::path::PathBuf;
use std::process::Command;

use diverlink::eval::protocol::EvalOptions;
use diverlink::eval::transfer::{self, TransferOptions};
use diverlink::synth::Families;

/// The built-in engine config with a coarse stride: the debug-build stream pass stays short.
fn fast_config(dir: &std::path::Path) -> PathBuf {
    let out = Command::new(env!("CARGO_BIN_EXE_diverlink"))
        .args(["config", "--print-default"])
        .output()
        .unwrap();
    let toml = String::from_utf8(out.stdout)
        .unwrap()
        .replacen("stride = 1", "stride = 10", 1);
    assert!(toml.contains("stride = 10"));
    let path = dir.join("engine.toml");
    std::fs::write(&path, toml).unwrap();
    path
}

fn tiny() -> TransferOptions {
    TransferOptions {
        // The fewest clips per class `train` accepts.
        clips_per_class: 5,
        divers: 2,
        streams: 1,
        stream_secs: (12.0, 12.0),
        test_clips_per_class: 1,
        test_divers: 2,
        test_streams: 1,
        test_stream_secs: (15.0, 15.0),
        ..TransferOptions::default()
    }
}

#[test]
fn transfer_trains_on_some_families_and_reports_the_held_out_ones() {
    let tmp = tempfile::tempdir().unwrap();
    let mut eval = EvalOptions::new(tmp.path().join("report"));
    eval.epochs = 1;
    eval.mlp_epochs = 1;
    eval.config = Some(fast_config(tmp.path()));
    let t = tiny();
    let report = transfer::run(&eval, &t).unwrap();

    assert!(report.trained);
    assert_eq!(report.train_families, Families::train().spec(Default::default()));
    assert_eq!(
        report.holdout_families,
        Families::holdout().spec(Default::default())
    );
    let perf = report.axes.iter().find(|a| a.axis == "perf").unwrap();
    assert_eq!(
        (perf.train.clone(), perf.holdout.clone()),
        (vec!["a".to_string()], vec!["b".to_string()])
    );
    assert!(report.axes.iter().all(|a| a.overlap.is_empty()));
    let names: Vec<&str> = report.sets.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "in-family",
            "held-out",
            "held-out perf only",
            "held-out camera only",
            "held-out noise only",
            "held-out activity only"
        ]
    );
    let held = report.set("held-out").unwrap();
    assert_eq!(held.families, report.holdout_families);
    assert_eq!(held.held_out_axes, ["perf", "camera", "noise", "activity"]);
    assert_eq!(held.clips, 11);
    assert!(held.models.contains_key("fused") && held.models.contains_key("sttr"));
    // Every held-out form is one training never saw; in-family forms all were.
    assert!(held.forms.iter().all(|f| !f.in_training && f.family == "b"));
    assert!(
        report
            .set("in-family")
            .unwrap()
            .forms
            .iter()
            .all(|f| f.in_training)
    );
    assert!(held.idle.iter().any(|r| r.kind == "hover"));
    assert!(
        held.idle
            .iter()
            .filter(|r| r.kind == "activity")
            .all(|r| r.in_training == Some(false))
    );
    assert_eq!(report.test_data_seed, transfer::TEST_DATA_SEED);
    assert_eq!(report.train_data_seed, Some(transfer::TRAIN_DATA_SEED));

    let md = std::fs::read_to_string(tmp.path().join("report/report.md")).unwrap();
    assert!(
        md.contains(&format!("held-out families: `{}`", report.holdout_families)),
        "{md}"
    );
    assert!(md.contains("| perf | a | b | - |"), "{md}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(tmp.path().join("report/report.json")).unwrap())
            .unwrap();
    assert_eq!(json["holdout_families"], report.holdout_families);
    assert!(tmp.path().join("report/bundle/bundle.json").is_file());
}

#[test]
fn the_command_line_runs_transfer_on_a_given_bundle() {
    let tmp = tempfile::tempdir().unwrap();
    let config = fast_config(tmp.path());
    let out_dir = tmp.path().join("rep");
    let out = Command::new(env!("CARGO_BIN_EXE_diverlink"))
        .args([
            "eval",
            "--protocol",
            "transfer",
            "--bundle",
            "models/default",
            "--config",
            config.to_str().unwrap(),
            "--holdout-families",
            "perf=b/camera=near",
            "--synth-clips-per-class",
            "1",
            "--synth-streams",
            "0",
            "--test-divers",
            "2",
            "--out",
            out_dir.to_str().unwrap(),
            "--quiet",
        ])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("held-out families: perf=b/camera=near/noise=tank/activity=none"),
        "{stdout}"
    );
    assert!(
        stdout.contains("training families: perf=classic/camera=standard/noise=tank/activity=none"),
        "{stdout}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("report.json")).unwrap()).unwrap();
    assert_eq!(json["trained"], false);
    let sets: Vec<&str> = json["sets"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["name"].as_str().unwrap())
        .collect();
    assert_eq!(
        sets,
        [
            "in-family",
            "held-out",
            "held-out perf only",
            "held-out camera only"
        ]
    );
}

#[test]
fn transfer_options_are_refused_without_the_transfer_protocol() {
    let tmp = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_diverlink"))
        .args(["eval", "--holdout-families", "perf=b", "--out"])
        .arg(tmp.path().join("rep"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("only apply with --protocol transfer"), "{stderr}");
    assert!(!tmp.path().join("rep/report.json").exists());
}
