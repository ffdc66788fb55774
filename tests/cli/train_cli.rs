//! `diverlink train` as a new user runs it: with no options on a small generated set, and refusing data
//! too small to train on.

use std::path::PathBuf;
use std::process::{Command, Output};

use diverlink::synth::{self, SynthOptions};
use serde_json::Value;

fn train(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_diverlink"))
        .arg("train")
        .args(args)
        .output()
        .expect("run diverlink train")
}

/// `diverlink train` on a fresh generated set (`seed`, `clips` per class from `divers` divers, no
/// recordings) into `<tmp>/bundle`, with `args` after `--data` and `--out`. Returns the run and the bundle
/// folder; `tmp` must outlive both.
fn train_on_synth(
    tmp: &tempfile::TempDir,
    seed: u64,
    clips: usize,
    divers: usize,
    args: &[&str],
) -> (Output, PathBuf) {
    let data = tmp.path().join("data");
    let opts = SynthOptions {
        seed,
        clips_per_class: clips,
        divers,
        streams: 0,
        ..SynthOptions::default()
    };
    synth::generate(&data, &opts).unwrap();
    let out = tmp.path().join("bundle");
    let hands = data.join("hands");
    let mut all = vec!["--data", hands.to_str().unwrap(), "--out", out.to_str().unwrap()];
    all.extend_from_slice(args);
    (train(&all), out)
}

/// What only keeps a debug build quick: coordinates, augmentation and split stay the defaults.
const QUICK: [&str; 6] = ["--preset", "authors-demo", "--epochs", "1", "--mlp-epochs", "1"];

fn text(o: &Output) -> String {
    format!(
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

#[test]
fn defaults_train_body_coordinates_with_the_transfer_recipe_and_diver_grouped_validation() {
    let tmp = tempfile::tempdir().unwrap();
    let (run, out) = train_on_synth(&tmp, 5, 8, 4, &[&QUICK[..], &["--quiet"]].concat());
    let said = text(&run);
    assert!(run.status.success(), "{said}");
    assert!(
        said.contains(
            "validation grouped by diver (4 divers in manifest.csv: 3 train, 1 validation, 0 held-out test)"
        ),
        "{said}"
    );
    // Every diver but the validation one trains: no test split unless asked for.
    assert!(said.contains("no test split"), "{said}");
    assert!(said.contains("warning: few clips per class (ASCEND 8"), "{said}");
    // Beside the in-family validation accuracy, the new bundle on families its data did not have; the
    // data's families.json (classic families) shares none with them.
    assert!(
        said.contains(
            "how far to trust it: the validation accuracy above (whose divers also chose the epoch)"
        ) && said.contains("synthetic held-out families (perf=b/"),
        "{said}"
    );
    assert!(
        said.contains("none of these families is in the training data"),
        "{said}"
    );
    let meta: Value = serde_json::from_slice(&std::fs::read(out.join("bundle.json")).unwrap()).unwrap();
    assert_eq!(meta["normaliser"]["coords"], "body", "{}", meta["normaliser"]);
    assert!(
        meta["data"]["split"]
            .as_str()
            .unwrap()
            .starts_with("validation grouped by diver"),
        "{}",
        meta["data"]["split"]
    );
    // The weights kept are their moving average, and the bundle says so.
    for model in ["sttr", "mlp"] {
        assert_eq!(
            meta[model]["training"]["ema_epochs"], 5.0,
            "{}",
            meta[model]["training"]
        );
    }
    let augment = meta["sttr"]["training"]["augment"].as_str().unwrap();
    assert!(
        augment.contains("mirror_prob: 0.5") && augment.contains("max_roll_deg: 20.0"),
        "{augment}"
    );
    // Clips alone (no recordings): the ST-TR still has a None class, learnt from clip-built windows, and
    // the summary says how many.
    assert_eq!(
        meta["sttr"]["classes"].as_array().unwrap().len(),
        12,
        "{}",
        meta["sttr"]["classes"]
    );
    assert_eq!(meta["sttr"]["classes"][11], "NONE");
    let negatives = meta["sttr"]["training"]["negatives"].as_str().unwrap_or_default();
    assert!(
        negatives.contains("onset") && negatives.contains("camera-motion"),
        "{negatives}"
    );
    assert!(said.contains("clip-built None:"), "{said}");
}

#[test]
fn a_test_split_of_whole_divers_is_one_flag_away() {
    let tmp = tempfile::tempdir().unwrap();
    let (run, out) = train_on_synth(
        &tmp,
        5,
        8,
        4,
        &[&QUICK[..], &["--holdout", "0.25", "--quiet"]].concat(),
    );
    let said = text(&run);
    assert!(run.status.success(), "{said}");
    assert!(
        said.contains(
            "validation grouped by diver (4 divers in manifest.csv: 2 train, 1 validation, 1 held-out test)"
        ),
        "{said}"
    );
    assert!(
        said.contains("test acc")
            && said.contains("how far to trust it: the test accuracy above is in-family"),
        "{said}"
    );
    let meta: Value = serde_json::from_slice(&std::fs::read(out.join("bundle.json")).unwrap()).unwrap();
    assert!(meta["sttr"]["test"]["accuracy"].is_number(), "{}", meta["sttr"]);
}

#[test]
fn no_clip_negatives_leaves_a_clips_only_sttr_without_none() {
    let tmp = tempfile::tempdir().unwrap();
    let (run, out) = train_on_synth(
        &tmp,
        6,
        6,
        3,
        &[&QUICK[..], &["--no-clip-negatives", "--quiet"]].concat(),
    );
    assert!(run.status.success(), "{}", text(&run));
    let meta: Value = serde_json::from_slice(&std::fs::read(out.join("bundle.json")).unwrap()).unwrap();
    assert_eq!(meta["sttr"]["classes"].as_array().unwrap().len(), 11);
    assert!(meta["sttr"]["training"].get("negatives").is_none());
}

#[test]
fn a_class_with_too_few_clips_is_refused_before_training() {
    let tmp = tempfile::tempdir().unwrap();
    let (run, out) = train_on_synth(&tmp, 6, 3, 3, &["--quiet"]);
    let said = text(&run);
    assert!(!run.status.success(), "{said}");
    assert!(
        said.contains("too few clips to train on: ASCEND 3, DESCEND 3") && said.contains("at least 5"),
        "{said}"
    );
    assert!(!out.join("bundle.json").exists(), "nothing is written");
}
