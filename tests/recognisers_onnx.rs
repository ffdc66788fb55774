//! ONNX Runtime runs the exported fixture models and agrees with PyTorch and with the built-in runtime
//! to 1e-4, directly and through bundles: `import-onnx`, `predict`, the Engine and `bench` treat an ONNX
//! bundle like a safetensors one, and bad ONNX bundles are refused naming the file. Needs ORT_DYLIB_PATH
//! (`source .venv/diverlink.env`); without it the tests fail.
#![cfg(feature = "onnx")]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use candle_core::{DType, Tensor};
use diverlink::Layout;
use diverlink::config::Config;
use diverlink::engine::Engine;
use diverlink::gesture::Gesture;
use diverlink::recognisers::bundle::{Architecture, ModelEntry, ModelFormat, OnnxEntry};
use diverlink::recognisers::onnx::{OnnxFrame, OnnxSequence};
use diverlink::recognisers::torch_import::{self, ImportOptions, OnnxImportOptions};
use diverlink::recognisers::weights::Weights;
use diverlink::recognisers::{
    Bundle, BundleError, FrameClassifier, MlpConfig, ModelKind, SequenceClassifier, SttrPreset,
};
use diverlink::synth::{SynthOptions, synth_recording};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/torch")
        .join(name)
}

fn require_ort() {
    if std::env::var_os("ORT_DYLIB_PATH").is_none() {
        panic!(
            "ORT_DYLIB_PATH is not set: run `bash scripts/setup.sh && source .venv/diverlink.env` (CI sets it)"
        );
    }
}

fn npy(path: &Path) -> Vec<f32> {
    Tensor::read_npy(path)
        .unwrap()
        .to_dtype(DType::F32)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1()
        .unwrap()
}

fn run_all(model: &mut dyn SequenceClassifier, x: &[f32]) -> Vec<f32> {
    let per = model.window_len() * model.layout().len();
    let c = model.num_classes();
    let mut out = vec![0f32; x.len() / per * c];
    for (xi, oi) in x.chunks_exact(per).zip(out.chunks_exact_mut(c)) {
        model.logits_into(xi, oi).unwrap();
    }
    out
}

fn run_frames(model: &mut dyn FrameClassifier, x: &[f32]) -> Vec<f32> {
    let per = model.layout().len();
    let c = model.num_classes();
    let mut out = vec![0f32; x.len() / per * c];
    for (xi, oi) in x.chunks_exact(per).zip(out.chunks_exact_mut(c)) {
        model.logits_into(xi, oi).unwrap();
    }
    out
}

fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0f32, f32::max)
}

fn diverlink(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_diverlink"))
        .args(args)
        .output()
        .expect("run diverlink")
}

fn ok(out: Output) -> Output {
    assert!(
        out.status.success(),
        "diverlink failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn failed(out: Output) -> String {
    assert!(!out.status.success(), "diverlink should have failed");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The paper ST-TR (225 features, 11 classes) and the 12-class MLP as safetensors, with the fixture's
/// normalisation: the reference bundle.
fn candle_bundle(dir: &Path) {
    let norm = torch_import::read_norm_npz(&fixture("norm.npz"), Layout::Holistic).unwrap();
    let opts = ImportOptions {
        preset: SttrPreset::Paper,
        features: 225,
        window: 60,
    };
    let (mut meta, w) = torch_import::import_sttr(&fixture("paper.safetensors"), &opts, Some(norm)).unwrap();
    meta.mlp = Some(ModelEntry {
        arch: Architecture::Mlp(MlpConfig::standard(225, 12)),
        weights: "mlp.safetensors".into(),
        classes: Gesture::ALL.to_vec(),
        temperature: 1.0,
        validation: None,
        test: None,
        training: None,
    });
    let mut weights = torch_import::weights_map(w);
    weights.insert(
        ModelKind::Mlp,
        Weights::read(&fixture("mlp.safetensors")).unwrap(),
    );
    Bundle::write(dir, &meta, &weights).unwrap();
}

/// The same two models as ONNX graphs (the ST-TR through `import_onnx`, the MLP added by hand).
fn onnx_bundle(dir: &Path) {
    let norm = torch_import::read_norm_npz(&fixture("norm.npz"), Layout::Holistic).unwrap();
    let opts = OnnxImportOptions {
        kind: ModelKind::Sttr,
        features: 225,
        window: 60,
        classes: None,
        temperature: 1.0,
    };
    let mut meta = torch_import::import_onnx(&fixture("paper.onnx"), &opts, Some(norm)).unwrap();
    meta.onnx.insert(
        ModelKind::Mlp,
        OnnxEntry {
            file: "mlp.onnx".into(),
            classes: Gesture::ALL.to_vec(),
            temperature: 1.0,
            source: "tests/fixtures/torch/mlp.onnx".into(),
            validation: None,
            test: None,
        },
    );
    let graphs = BTreeMap::from([
        (ModelKind::Sttr, fixture("paper.onnx")),
        (ModelKind::Mlp, fixture("mlp.onnx")),
    ]);
    Bundle::write_with_onnx(dir, &meta, &BTreeMap::new(), &graphs).unwrap();
}

#[test]
fn onnx_runtime_matches_pytorch_and_candle() {
    require_ort();
    for (preset, name, layout, classes) in [
        (SttrPreset::Paper, "paper", Layout::Holistic, 11),
        (SttrPreset::AuthorsDemo, "authors-demo", Layout::Hands, 12),
    ] {
        let x = npy(&fixture(&format!("{name}.input.npy")));
        let want = npy(&fixture(&format!("{name}.logits.npy")));
        let mut onnx = OnnxSequence::open(&fixture(&format!("{name}.onnx")), layout, 60, classes, 1)
            .unwrap_or_else(|e| panic!("{e}"));
        let got_onnx = run_all(&mut onnx, &x);
        assert!(
            max_diff(&got_onnx, &want) < 1e-4,
            "{name}: ORT vs PyTorch {}",
            max_diff(&got_onnx, &want)
        );

        let opts = ImportOptions {
            preset,
            features: layout.len(),
            window: 60,
        };
        let (meta, w) =
            torch_import::import_sttr(&fixture(&format!("{name}.safetensors")), &opts, None).unwrap();
        let dir = tempfile::tempdir().unwrap();
        Bundle::write(dir.path(), &meta, &torch_import::weights_map(w)).unwrap();
        let mut ours = Bundle::load(dir.path()).unwrap().sttr().unwrap();
        let got = run_all(ours.as_mut(), &x);
        assert!(
            max_diff(&got, &got_onnx) < 1e-4,
            "{name}: candle-side vs ORT {}",
            max_diff(&got, &got_onnx)
        );
        let mut short = vec![0f32; 11];
        assert!(onnx.logits_into(&x[..10], &mut short).is_err());
    }

    let x = npy(&fixture("mlp.input.npy"));
    let want = npy(&fixture("mlp.logits.npy"));
    let mut mlp = OnnxFrame::open(&fixture("mlp.onnx"), Layout::Holistic, 12, 1).unwrap();
    let got = run_frames(&mut mlp, &x);
    assert!(
        max_diff(&got, &want) < 1e-4,
        "MLP: ORT vs PyTorch {}",
        max_diff(&got, &want)
    );
}

#[test]
fn onnx_bundle_equals_candle_bundle_through_predict_and_engine() {
    require_ort();
    let tmp = tempfile::tempdir().unwrap();
    let (candle, onnx) = (tmp.path().join("candle"), tmp.path().join("onnx"));
    candle_bundle(&candle);
    onnx_bundle(&onnx);
    let (cb, ob) = (Bundle::load(&candle).unwrap(), Bundle::load(&onnx).unwrap());
    assert_eq!(ob.meta.format_version, 2);
    assert_eq!(cb.meta.format_version, 1);
    assert_eq!(ob.format(ModelKind::Sttr), Some(ModelFormat::Onnx));
    assert_eq!(ob.format(ModelKind::Mlp), Some(ModelFormat::Onnx));
    assert_eq!(cb.format(ModelKind::Sttr), Some(ModelFormat::Safetensors));
    assert_eq!(ob.model_classes(ModelKind::Sttr).unwrap().len(), 11);
    assert_eq!(ob.normaliser(), cb.normaliser());
    assert!(ob.weights(ModelKind::Sttr).is_none());
    assert_ne!(ob.hash(), cb.hash());

    // `diverlink predict` on windows (ST-TR) and frames (MLP), raw and normalised.
    for (input, want, extra) in [
        ("paper.input.npy", Some("paper.logits.npy"), None),
        ("paper.input.npy", None, Some("--normalise")),
        ("mlp.input.npy", Some("mlp.logits.npy"), None),
        ("mlp.input.npy", None, Some("--normalise")),
    ] {
        let mut got = Vec::new();
        for (tag, dir) in [("candle", &candle), ("onnx", &onnx)] {
            let out = tmp.path().join(format!("{tag}.npy"));
            let input_path = fixture(input);
            let mut args = vec![
                "predict",
                "--bundle",
                s(dir),
                "--input",
                s(&input_path),
                "--out",
                s(&out),
            ];
            args.extend(extra);
            let stderr = String::from_utf8(ok(diverlink(&args)).stderr).unwrap();
            let format = if tag == "onnx" { "onnx" } else { "safetensors" };
            assert!(stderr.contains(format), "{stderr}");
            got.push(npy(&out));
        }
        let d = max_diff(&got[0], &got[1]);
        assert!(d < 1e-4, "{input} {extra:?}: predict candle vs ONNX bundle {d}");
        if let Some(want) = want {
            let d = max_diff(&got[1], &npy(&fixture(want)));
            assert!(d < 1e-4, "{input}: ONNX bundle vs PyTorch {d}");
        }
        assert!(got[1].iter().all(|v| v.is_finite()));
    }

    // The engine: clip logits and a streamed recording, decision by decision.
    let rec = synth_recording(&SynthOptions::default(), 0);
    let frames = &rec.frames(Layout::Holistic)[..150];
    let mut config = Config::for_bundle(&cb).unwrap();
    config.window.stride = 15;
    let mut ec = Engine::new(&cb, config.clone()).unwrap();
    let mut eo = Engine::new(&ob, config).unwrap();
    let (lc, lo) = (ec.clip_logits(frames).unwrap(), eo.clip_logits(frames).unwrap());
    let (sc, so) = (lc.sttr.unwrap(), lo.sttr.unwrap());
    assert!(
        max_diff(&sc, &so) < 1e-4,
        "engine ST-TR logits {}",
        max_diff(&sc, &so)
    );
    assert!(!lc.mlp.is_empty(), "the synthetic clip has hands");
    assert!(
        max_diff(&lc.mlp, &lo.mlp) < 1e-4,
        "engine MLP logits {}",
        max_diff(&lc.mlp, &lo.mlp)
    );
    let mut steps = 0;
    for (i, f) in frames.iter().enumerate() {
        let t = i as f64 / 30.0;
        let (dc, dob) = (ec.push(f, t).unwrap(), eo.push(f, t).unwrap());
        assert_eq!(dc.is_some(), dob.is_some());
        if let (Some(a), Some(b)) = (dc, dob) {
            steps += 1;
            assert_eq!(
                (a.gesture, a.sttr.0, a.mlp.0),
                (b.gesture, b.sttr.0, b.mlp.0),
                "frame {i}"
            );
            for (x, y) in [
                (a.confidence, b.confidence),
                (a.sttr.1, b.sttr.1),
                (a.mlp.1, b.mlp.1),
            ] {
                assert!((x - y).abs() < 1e-4, "frame {i}: {a:?} vs {b:?}");
            }
        }
    }
    assert!(steps >= 3, "{steps} decisions");
    assert_eq!(ec.stats().sttr_runs, eo.stats().sttr_runs);
}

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
    let msg = failed(diverlink(&[
        "import-onnx",
        "--model",
        s(&fixture("authors-demo.onnx")),
        "--features",
        "225",
        "--out",
        s(&out_dir),
    ]));
    assert!(
        msg.contains("authors-demo.onnx") && msg.contains("(?, 60, 126)") && msg.contains("(N, 60, 225)"),
        "{msg}"
    );
    assert!(!out_dir.exists());
    let msg = failed(diverlink(&[
        "import-onnx",
        "--model",
        s(&fixture("paper.onnx")),
        "--features",
        "225",
        "--classes",
        "12",
        "--out",
        s(&out_dir),
    ]));
    assert!(msg.contains("paper.onnx") && msg.contains("12 classes"), "{msg}");
    let msg = failed(diverlink(&[
        "import-onnx",
        "--model",
        s(&fixture("paper.onnx")),
        "--kind",
        "mlp",
        "--features",
        "225",
        "--out",
        s(&out_dir),
    ]));
    assert!(msg.contains("paper.onnx") && msg.contains("(N, 225)"), "{msg}");
    let msg = failed(diverlink(&[
        "import-onnx",
        "--model",
        s(&tmp.path().join("absent.onnx")),
        "--features",
        "225",
        "--out",
        s(&out_dir),
    ]));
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
