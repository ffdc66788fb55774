//! report.json carries the agreed schema, and its figures are the metrics of the runs it aggregates.

use std::collections::BTreeMap;

use diverlink::Gesture;
use diverlink::eval::metrics::Confusion;
use diverlink::eval::report::{Model, ModelReport, Report, StreamsReport};
use diverlink::eval::streams::{self, Step, StreamOptions};
use diverlink::eval::transfer::check::FamilyCheck;
use diverlink::sdg11::{Recording, Segment};
use diverlink::{Frame, Layout};
use serde_json::Value;

/// Two runs: a perfect one and one that calls every dynamic gesture NONE.
fn runs() -> Vec<Confusion> {
    let perfect = Confusion::from_pairs(Gesture::SDG11.iter().flat_map(|g| [(*g, *g), (*g, *g)]));
    let static_only = Confusion::from_pairs(Gesture::SDG11.iter().flat_map(|g| {
        let p = if g.default_kind() == diverlink::Kind::Dynamic {
            Gesture::None
        } else {
            *g
        };
        [(*g, p), (*g, p)]
    }));
    vec![perfect, static_only]
}

fn report() -> Report {
    let m = ModelReport::from_runs(&runs());
    let rec = Recording {
        name: "r".into(),
        frames: vec![Frame::empty(Layout::Hands); 300],
        fps: 30.0,
        segments: vec![Segment {
            start: 30,
            end: 90,
            label: Gesture::Stop,
        }],
    };
    let steps: Vec<Step> = (0..300)
        .map(|f| Step {
            frame: f,
            gesture: Gesture::None,
            fired: false,
        })
        .collect();
    let s = streams::score_steps(&rec, &steps, &StreamOptions::default());
    Report {
        data: "tests".into(),
        split: "stratified".into(),
        runs: 2,
        seeds: vec![0, 1],
        bundle: None,
        trained_bundles: vec!["a".into(), "b".into()],
        config_hash: "c".into(),
        config_source: "built-in default".into(),
        layout: "hands".into(),
        test_clips: 22,
        models: Model::ALL
            .iter()
            .map(|k| (k.key().to_string(), m.clone()))
            .collect::<BTreeMap<_, _>>(),
        streams: Some(StreamsReport::new(&s, 1.0)),
        sweep: None,
        family_check: Some(FamilyCheck {
            families: "perf=b/camera=near".into(),
            data_seed: 2000,
            clips: 88,
            recordings: 4,
            fused: 0.625,
            sttr: 0.5,
            mlp: 0.25,
            events: 30,
            detected: 12,
            false_commands_per_10min_idle: Some(4.5),
            false_non_stop_per_10min_idle: Some(1.5),
            shared_with_training: Some(vec!["camera near".into()]),
            seconds: 1.0,
        }),
        figures: vec![],
        notes: vec![],
        seconds: 1.0,
        command: "diverlink eval".into(),
    }
}

fn num(v: &Value, path: &[&str]) -> f64 {
    let mut cur = v;
    for p in path {
        cur = cur
            .get(p)
            .unwrap_or_else(|| panic!("report.json lacks {}", path.join(".")));
    }
    cur.as_f64()
        .unwrap_or_else(|| panic!("{} is not a number: {cur}", path.join(".")))
}

#[test]
fn report_json_has_the_agreed_schema_and_figures() {
    let dir = tempfile::tempdir().unwrap();
    report().write(dir.path()).unwrap();
    let v: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("report.json")).unwrap()).unwrap();
    assert!(v["data"].is_string() && v["split"].is_string());
    assert_eq!(v["runs"], 2);
    for model in ["sttr", "mlp", "lstm", "fused"] {
        let m = &v["models"][model];
        // Run 1 perfect, run 2 right on the 6 static classes only (12 of 22 clips).
        assert!((num(m, &["accuracy", "mean"]) - (1.0 + 12.0 / 22.0) / 2.0).abs() < 1e-12);
        let std = (((1.0 - 12.0 / 22.0) / 2.0f64).powi(2) * 2.0).sqrt();
        assert!((num(m, &["accuracy", "std"]) - std).abs() < 1e-12);
        for key in ["macro_f1", "weighted_f1"] {
            let mean = num(m, &[key, "mean"]);
            assert!(mean > 0.5 && mean < 1.0, "{model} {key} {mean}");
            num(m, &[key, "std"]);
        }
        for g in Gesture::SDG11 {
            num(m, &["per_class", g.name(), "precision"]);
            let recall = num(m, &["per_class", g.name(), "recall"]);
            let want = if g.default_kind() == diverlink::Kind::Dynamic {
                0.5
            } else {
                1.0
            };
            assert_eq!(recall, want, "{model} {g} recall");
        }
        assert_eq!(num(m, &["static", "accuracy", "mean"]), 1.0);
        assert_eq!(num(m, &["dynamic", "accuracy", "mean"]), 0.5);
    }
    let s = &v["streams"];
    assert_eq!(s["events"], 1);
    assert_eq!(s["detected"], 0);
    for key in ["command_precision", "median_latency_s"] {
        assert!(
            s[key].is_null(),
            "{key} is undefined without commands: {}",
            s[key]
        );
    }
    assert_eq!(num(s, &["false_commands_per_min"]), 0.0);
    assert_eq!(num(s, &["flicker_per_min"]), 0.0);
    assert_eq!(num(s, &["none_share"]), 1.0);
    // One STOP, no command: one edit on one sign.
    assert_eq!(num(s, &["levenshtein_accuracy"]), 0.0);
    assert_eq!(
        (s["signs"].as_u64(), s["edit_distance"].as_u64()),
        (Some(1), Some(1))
    );
    let c = &v["family_check"];
    assert_eq!(num(c, &["fused"]), 0.625);
    assert_eq!(num(c, &["false_commands_per_10min_idle"]), 4.5);
    assert_eq!(num(c, &["false_non_stop_per_10min_idle"]), 1.5);
    let md = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
    assert!(
        md.contains("## How far to trust these figures")
            && md.contains("fused 0.625, ST-TR 0.500, MLP 0.250; 12 of 30 signs commanded, 4.5 false commands per 10 idle min (1.5 not STOP)")
            && md.contains(
                "not all held out: the training data came from the same generator with camera near"
            ),
        "{md}"
    );
    assert!(
        md.contains("| Fused engine |")
            && md.contains("BUDDY_UP")
            && md.contains("Continuous recordings")
            && md.contains(
                "| Levenshtein accuracy (command sequence vs sign sequence) | 0.000 (1 edits over 1 signs) |"
            )
    );
}

#[test]
fn pooled_confusion_sums_the_runs() {
    let m = ModelReport::from_runs(&runs());
    let c = m.pooled_confusion();
    assert_eq!(c.total(), 44);
    assert_eq!(c.count(Gesture::BuddyUp, Gesture::None), 2);
    assert_eq!(c.count(Gesture::Okay, Gesture::Okay), 4);
}
