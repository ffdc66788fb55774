//! ONNX models in bundles: `import-onnx` makes them, `eval` and `bench` run them like safetensors
//! bundles, and bad ONNX models and bundles are refused naming the file. Needs ORT_DYLIB_PATH
//! (`source .venv/diverlink.env`); without it the tests fail.

use crate::onnx_common;

use std::path::Path;
use std::process::Command;

use diverlink::gesture::Gesture;
use diverlink::recognisers::bundle::ModelFormat;
use diverlink::recognisers::{Bundle, BundleError, ModelKind};
use onnx_common::*;

#[test]
fn import_onnx_then_eval_and_bench_run_on_the_bundle() {
    require_ort();
    let tmp = tempfile::tempdir().unwrap();
    let sttr = tmp.path().join("sttr");
    let out = ok(diverlink(&[
        "import-onnx",
        "--model",
        s(&fixture("paper.onnx")),
        "--features",
        "225",
        "--norm",
        s(&fixture("norm.npz")),
        "--out",
        s(&sttr),
    ]));
    assert!(String::from_utf8_lossy(&out.stdout).contains("11 classes"));
    assert!(sttr.join("sttr.onnx").is_file());
    let b = Bundle::load(&sttr).unwrap();
    assert!(b.normaliser().is_some() && b.has(ModelKind::Sttr) && !b.has(ModelKind::Mlp));
    let x = npy(&fixture("paper.input.npy"));
    let got = run_all(b.sttr().unwrap().as_mut(), &x);
    assert!(max_diff(&got, &npy(&fixture("paper.logits.npy"))) < 1e-4);

    let mlp = tmp.path().join("mlp");
    ok(diverlink(&[
        "import-onnx",
        "--model",
        s(&fixture("mlp.onnx")),
        "--kind",
        "mlp",
        "--features",
        "225",
        "--out",
        s(&mlp),
    ]));
    let b = Bundle::load(&mlp).unwrap();
    assert_eq!(b.mlp().unwrap().num_classes(), 12);

    // The pair made on the command line: the MLP added to the ST-TR's bundle.
    let pair = tmp.path().join("pair");
    let norm = fixture("norm.npz");
    let import = |kind: &str, model: &str, add: bool| {
        let model = fixture(model);
        let mut args = vec![
            "import-onnx",
            "--model",
            s(&model),
            "--kind",
            kind,
            "--features",
            "225",
        ];
        args.extend(if add {
            vec!["--add"]
        } else {
            vec!["--norm", s(&norm)]
        });
        args.extend(["--out", s(&pair)]);
        diverlink(&args)
    };
    ok(import("sttr", "paper.onnx", false));
    ok(import("mlp", "mlp.onnx", true));
    let b = Bundle::load(&pair).unwrap();
    assert_eq!(b.format(ModelKind::Sttr), Some(ModelFormat::Onnx));
    assert_eq!(b.format(ModelKind::Mlp), Some(ModelFormat::Onnx));
    assert!(b.normaliser().is_some());
    let msg = failed(import("mlp", "authors-demo.onnx", true));
    assert!(msg.contains("authors-demo.onnx"), "{msg}");

    // eval --bundle: the ONNX pair scores exactly as the safetensors pair on the same data.
    let data = tmp.path().join("data");
    ok(diverlink(&[
        "synth",
        "--out",
        s(&data),
        "--clips-per-class",
        "1",
        "--divers",
        "2",
        "--streams",
        "1",
        "--stream-secs",
        "10",
        "11",
    ]));
    let config = tmp.path().join("engine.toml");
    let toml = String::from_utf8(ok(diverlink(&["config", "--print-default"])).stdout).unwrap();
    std::fs::write(&config, toml.replacen("stride = 1", "stride = 10", 1)).unwrap();
    let candle = tmp.path().join("candle");
    candle_bundle(&candle);
    let mut reports = Vec::new();
    for bundle in [&pair, &candle] {
        let out = bundle.with_extension("report");
        let holistic = data.join("holistic");
        ok(diverlink(&[
            "eval",
            "--data",
            s(&holistic),
            "--bundle",
            s(bundle),
            "--config",
            s(&config),
            "--out",
            s(&out),
            "--quiet",
        ]));
        let r: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
        reports.push(r);
    }
    for key in ["sttr", "mlp", "fused"] {
        assert!(
            reports[0]["models"].get(key).is_some(),
            "{key} in {}",
            reports[0]["models"]
        );
    }
    assert_eq!(reports[0]["models"], reports[1]["models"]);
    assert_eq!(reports[0]["streams"], reports[1]["streams"]);

    // bench: both models and the whole engine per frame.
    let out = ok(diverlink(&[
        "bench",
        "--bundle",
        s(&pair),
        "--json",
        "--calls",
        "30",
    ]));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("bench --json prints JSON");
    for key in ["sttr", "mlp", "engine"] {
        let median = v[key]["median_us"]
            .as_f64()
            .unwrap_or_else(|| panic!("no {key} in {v}"));
        assert!(
            median > 0.0 && v[key]["p99_us"].as_f64().unwrap() >= median,
            "{v}"
        );
        assert_eq!(v[key]["calls"], 30);
    }
    let out = ok(diverlink(&[
        "bench",
        "--bundle",
        s(&sttr),
        "--json",
        "--calls",
        "10",
    ]));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(
        v["sttr"]["median_us"].as_f64().unwrap() > 0.0 && v.get("mlp").is_none(),
        "{v}"
    );
}

fn edit_meta(dir: &Path, f: impl FnOnce(&mut serde_json::Value)) {
    let path = dir.join("bundle.json");
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    f(&mut v);
    std::fs::write(&path, serde_json::to_string(&v).unwrap()).unwrap();
}

fn load_err(dir: &Path) -> (BundleError, String) {
    let err = Bundle::load(dir).err().expect("the bundle should be refused");
    let msg = err.to_string();
    (err, msg)
}

#[test]
fn bad_onnx_models_and_bundles_are_refused_naming_the_file() {
    require_ort();
    let tmp = tempfile::tempdir().unwrap();
    let fresh = || {
        let dir = tempfile::tempdir_in(tmp.path()).unwrap();
        onnx_bundle(dir.path());
        dir
    };

    // import-onnx checks the graph before writing anything.
    let out_dir = tmp.path().join("never");
    let refused = |model: &Path, extra: &[&str]| {
        let mut args = vec!["import-onnx", "--model", s(model), "--features", "225"];
        args.extend_from_slice(extra);
        args.extend_from_slice(&["--out", s(&out_dir)]);
        failed(diverlink(&args))
    };
    let msg = refused(&fixture("authors-demo.onnx"), &[]);
    assert!(
        msg.contains("authors-demo.onnx") && msg.contains("(?, 60, 126)") && msg.contains("(N, 60, 225)"),
        "{msg}"
    );
    assert!(!out_dir.exists());
    let msg = refused(&fixture("paper.onnx"), &["--classes", "12"]);
    assert!(msg.contains("paper.onnx") && msg.contains("12 classes"), "{msg}");
    let msg = refused(&fixture("paper.onnx"), &["--kind", "mlp"]);
    assert!(msg.contains("paper.onnx") && msg.contains("(N, 225)"), "{msg}");
    let msg = refused(&tmp.path().join("absent.onnx"), &[]);
    assert!(msg.contains("absent.onnx"), "{msg}");

    // Wrong class count in the metadata.
    let dir = fresh();
    edit_meta(dir.path(), |v| {
        v["sttr"]["classes"] = serde_json::to_value(Gesture::ALL).unwrap()
    });
    let (err, msg) = load_err(dir.path());
    assert!(
        matches!(
            err,
            BundleError::OnnxModel {
                model: ModelKind::Sttr,
                ..
            }
        ),
        "{err:?}"
    );
    assert!(
        msg.contains("sttr.onnx") && msg.contains("(?, 11)") && msg.contains("12 classes"),
        "{msg}"
    );

    // Wrong feature count: the layout says hands, the graphs read 225 values.
    let dir = fresh();
    edit_meta(dir.path(), |v| {
        v["layout"] = "hands".into();
        v["normaliser"] = serde_json::Value::Null;
    });
    let (_, msg) = load_err(dir.path());
    assert!(msg.contains("sttr.onnx") && msg.contains("(N, 60, 126)"), "{msg}");

    // Wrong window.
    let dir = fresh();
    edit_meta(dir.path(), |v| v["window"] = 30.into());
    let (_, msg) = load_err(dir.path());
    assert!(msg.contains("sttr.onnx") && msg.contains("(N, 30, 225)"), "{msg}");

    // A sequence graph in the MLP's place.
    let dir = fresh();
    std::fs::copy(fixture("paper.onnx"), dir.path().join("mlp.onnx")).unwrap();
    let (err, msg) = load_err(dir.path());
    assert!(
        matches!(
            err,
            BundleError::OnnxModel {
                model: ModelKind::Mlp,
                ..
            }
        ),
        "{err:?}"
    );
    assert!(msg.contains("mlp.onnx") && msg.contains("(N, 225)"), "{msg}");

    // Missing and corrupt files.
    let dir = fresh();
    std::fs::remove_file(dir.path().join("sttr.onnx")).unwrap();
    let (err, msg) = load_err(dir.path());
    assert!(
        matches!(err, BundleError::OnnxFile { .. }) && msg.contains("sttr.onnx"),
        "{msg}"
    );
    let dir = fresh();
    std::fs::write(dir.path().join("mlp.onnx"), b"not an onnx graph").unwrap();
    let (err, msg) = load_err(dir.path());
    assert!(
        matches!(
            err,
            BundleError::OnnxModel {
                model: ModelKind::Mlp,
                ..
            }
        ),
        "{err:?}"
    );
    assert!(msg.contains("mlp.onnx"), "{msg}");

    // Format version and format name.
    let dir = fresh();
    edit_meta(dir.path(), |v| v["format_version"] = 1.into());
    let (err, msg) = load_err(dir.path());
    assert!(
        matches!(err, BundleError::OnnxVersion { found: 1, .. }),
        "{err:?}"
    );
    assert!(
        msg.contains("bundle.json") && msg.contains("format_version 2"),
        "{msg}"
    );
    let dir = fresh();
    edit_meta(dir.path(), |v| {
        v["sttr"].as_object_mut().unwrap().remove("file");
    });
    let (_, msg) = load_err(dir.path());
    assert!(msg.contains("bundle.json") && msg.contains("file"), "{msg}");

    // Without ONNX Runtime to load, the error names the model's file and the variable.
    let dir = fresh();
    let out = Command::new(env!("CARGO_BIN_EXE_diverlink"))
        .env_remove("ORT_DYLIB_PATH")
        .args(["predict", "--bundle", s(dir.path()), "--input"])
        .arg(fixture("paper.input.npy"))
        .arg("--out")
        .arg(dir.path().join("logits.npy"))
        .output()
        .unwrap();
    let msg = failed(out);
    assert!(
        msg.contains("sttr.onnx") && msg.contains("ORT_DYLIB_PATH"),
        "{msg}"
    );

    // A running model reports a bad input length rather than panicking.
    let b = Bundle::load(fresh().path()).unwrap();
    let mut m = b.mlp().unwrap();
    let mut out = vec![0f32; 12];
    assert!(m.logits_into(&[0.0; 10], &mut out).is_err());
    assert!(m.logits_into(&[0.0; 225], &mut out[..11]).is_err());
}
