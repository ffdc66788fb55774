//! The committed default bundle loads and runs; a corrupt bundle is refused with a clear error; format
//! version 1 bundles read and write unchanged; an ONNX model entry needs the `onnx` feature.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use diverlink::default_bundle_dir;
use diverlink::gesture::Gesture;
use diverlink::keypoints::Layout;
use diverlink::recognisers::bundle::{BundleMeta, ModelFormat, OnnxEntry};
use diverlink::recognisers::weights::Weights;
use diverlink::recognisers::{Bundle, BundleError, ModelKind};

fn copy_default(to: &Path) {
    for entry in std::fs::read_dir(default_bundle_dir()).unwrap() {
        let entry = entry.unwrap();
        std::fs::copy(entry.path(), to.join(entry.file_name())).unwrap();
    }
}

fn edit_meta(dir: &Path, f: impl FnOnce(&mut serde_json::Value)) {
    let path = dir.join("bundle.json");
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    f(&mut v);
    std::fs::write(&path, serde_json::to_string(&v).unwrap()).unwrap();
}

#[test]
fn default_bundle_loads_and_runs() {
    let b = Bundle::load(&default_bundle_dir()).unwrap();
    assert_eq!(b.window_len(), 60);
    assert_eq!(b.layout().len(), 225);
    assert!(b.normaliser().is_some());
    assert_eq!(b.hash().len(), 64);
    let mut sttr = b.sttr().expect("default bundle has an ST-TR");
    let mut mlp = b.mlp().expect("default bundle has an MLP");
    assert_eq!(mlp.num_classes(), 12);
    let mut out = vec![0f32; sttr.num_classes()];
    sttr.logits_into(&vec![0.0; 60 * 225], &mut out).unwrap();
    assert!(out.iter().all(|v| v.is_finite()));
    let mut out = vec![0f32; 12];
    mlp.logits_into(&[0.0; 225], &mut out).unwrap();
    assert!(out.iter().all(|v| v.is_finite()));
    assert!(b.temperature(ModelKind::Sttr) > 0.0);
    assert_eq!(b.temperature(ModelKind::Lstm), 1.0);
}

#[test]
fn corrupt_bundles_give_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let err = Bundle::load(dir.path()).err().unwrap();
    assert!(
        matches!(err, BundleError::NotABundle { .. }) && err.to_string().contains("bundle.json"),
        "{err}"
    );

    copy_default(dir.path());
    edit_meta(dir.path(), |v| v["format_version"] = 99.into());
    let err = Bundle::load(dir.path()).err().unwrap();
    assert!(
        matches!(err, BundleError::UnknownVersion { found: 99, .. }),
        "{err}"
    );
    assert!(err.to_string().contains("version 99"), "{err}");

    copy_default(dir.path());
    edit_meta(dir.path(), |v| v["layout"] = "hands".into());
    let err = Bundle::load(dir.path()).err().unwrap();
    assert!(
        matches!(
            err,
            BundleError::FeatureMismatch {
                features: 225,
                expected: 126,
                ..
            }
        ) || matches!(err, BundleError::NormaliserLayout { .. }),
        "{err}"
    );

    copy_default(dir.path());
    edit_meta(dir.path(), |v| v["normaliser"] = serde_json::Value::Null);
    edit_meta(dir.path(), |v| v["layout"] = "hands".into());
    let err = Bundle::load(dir.path()).err().unwrap();
    let msg = err.to_string();
    assert!(msg.contains("225 features") && msg.contains("hands"), "{msg}");

    copy_default(dir.path());
    let path = dir.path().join("mlp.safetensors");
    let mut w = Weights::read(&path).unwrap();
    w.remove("layers.1.bias");
    w.write(&path).unwrap();
    let msg = Bundle::load(dir.path()).err().unwrap().to_string();
    assert!(
        msg.contains("missing tensor \"layers.1.bias\"") && msg.contains("mlp.safetensors"),
        "{msg}"
    );

    copy_default(dir.path());
    let mut w = Weights::read(&path).unwrap();
    w.insert("layers.1.bias", vec![3], vec![0.0; 3]);
    w.write(&path).unwrap();
    let msg = Bundle::load(dir.path()).err().unwrap().to_string();
    assert!(
        msg.contains("layers.1.bias") && msg.contains("[3]") && msg.contains("[64]"),
        "{msg}"
    );

    copy_default(dir.path());
    std::fs::write(&path, b"not safetensors").unwrap();
    let msg = Bundle::load(dir.path()).err().unwrap().to_string();
    assert!(msg.contains("not a valid safetensors"), "{msg}");

    copy_default(dir.path());
    edit_meta(dir.path(), |v| v["mlp"]["temperature"] = (-1.0).into());
    assert!(matches!(
        Bundle::load(dir.path()).err().unwrap(),
        BundleError::Temperature { .. }
    ));

    copy_default(dir.path());
    edit_meta(dir.path(), |v| v["mlp"]["format"] = "tflite".into());
    let err = Bundle::load(dir.path()).err().unwrap();
    let msg = err.to_string();
    assert!(matches!(err, BundleError::Meta { .. }), "{err:?}");
    assert!(
        msg.contains("bundle.json") && msg.contains("unknown model format \"tflite\""),
        "{msg}"
    );
}

#[test]
fn version_1_bundles_load_and_write_unchanged() {
    let b = Bundle::load(&default_bundle_dir()).unwrap();
    assert_eq!(b.meta.format_version, 1);
    assert!(b.meta.onnx.is_empty());
    assert_eq!(b.format(ModelKind::Sttr), Some(ModelFormat::Safetensors));
    let weights: BTreeMap<ModelKind, Weights> = ModelKind::ALL
        .into_iter()
        .filter_map(|k| b.weights(k).map(|w| (k, w.clone())))
        .collect();
    let dir = tempfile::tempdir().unwrap();
    Bundle::write(dir.path(), &b.meta, &weights).unwrap();
    let read = |d: &Path| std::fs::read(d.join("bundle.json")).unwrap();
    let value = |bytes: &[u8]| serde_json::from_slice::<serde_json::Value>(bytes).unwrap();
    // Same content as the committed file (serde_json's float parsing may move a figure by one ulp, so
    // the text is compared after a second round trip, which must be a fixed point).
    assert_eq!(value(&read(dir.path())), value(&read(&default_bundle_dir())));
    let again = tempfile::tempdir().unwrap();
    let b1 = Bundle::load(dir.path()).unwrap();
    Bundle::write(again.path(), &b1.meta, &weights).unwrap();
    assert!(
        read(again.path()) == read(dir.path()),
        "a safetensors-only bundle must be written exactly as format version 1"
    );
    assert_eq!(Bundle::load(again.path()).unwrap().hash(), b1.hash());

    // An explicit "format": "safetensors", and a version-2 file without ONNX models, read the same.
    copy_default(dir.path());
    edit_meta(dir.path(), |v| {
        v["format_version"] = 2.into();
        v["mlp"]["format"] = "safetensors".into();
    });
    let b2 = Bundle::load(dir.path()).unwrap();
    assert_eq!(b2.format(ModelKind::Mlp), Some(ModelFormat::Safetensors));
    assert_eq!(b2.meta.mlp, b.meta.mlp);
}

fn onnx_fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/torch/paper.onnx")
}

/// A bundle whose ST-TR is the fixture's exported paper model.
fn onnx_meta() -> BundleMeta {
    let mut meta = BundleMeta::new(Layout::Holistic, 60);
    meta.onnx.insert(
        ModelKind::Sttr,
        OnnxEntry {
            file: "sttr.onnx".into(),
            classes: Gesture::ALL[..11].to_vec(),
            temperature: 1.0,
            source: "paper.onnx".into(),
            validation: None,
            test: None,
        },
    );
    meta
}

#[test]
fn an_onnx_entry_is_written_as_version_2_and_needs_the_onnx_feature() {
    let dir = tempfile::tempdir().unwrap();
    let meta = onnx_meta();
    let graphs = BTreeMap::from([(ModelKind::Sttr, onnx_fixture())]);
    Bundle::write_with_onnx(dir.path(), &meta, &BTreeMap::new(), &graphs).unwrap();
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("bundle.json")).unwrap()).unwrap();
    assert_eq!(json["format_version"], 2);
    assert_eq!(json["sttr"]["format"], "onnx");
    assert_eq!(json["sttr"]["file"], "sttr.onnx");
    assert!(json["sttr"].get("arch").is_none() && json["mlp"].is_null());
    // The file is in place now, so a plain write (no graphs given) keeps it.
    Bundle::write(dir.path(), &meta, &BTreeMap::new()).unwrap();

    let loaded = Bundle::load(dir.path());
    if cfg!(feature = "onnx") {
        let b = loaded.unwrap_or_else(|e| panic!("{e} (is ORT_DYLIB_PATH set?)"));
        assert_eq!(b.format(ModelKind::Sttr), Some(ModelFormat::Onnx));
        assert_eq!(b.sttr().unwrap().num_classes(), 11);
        assert_eq!(b.classes().len(), 11);
    } else {
        let err = loaded.err().expect("an ONNX bundle without the onnx feature");
        let msg = err.to_string();
        assert!(
            matches!(
                err,
                BundleError::OnnxDisabled {
                    model: ModelKind::Sttr,
                    ..
                }
            ),
            "{err:?}"
        );
        assert!(
            msg.contains("sttr.onnx") && msg.contains("--features onnx"),
            "{msg}"
        );

        let out = std::process::Command::new(env!("CARGO_BIN_EXE_diverlink"))
            .args(["import-onnx", "--model"])
            .arg(onnx_fixture())
            .args(["--features", "225", "--out"])
            .arg(dir.path().join("never"))
            .output()
            .unwrap();
        let msg = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && msg.contains("paper.onnx") && msg.contains("--features onnx"),
            "{msg}"
        );
    }

    // A model has one entry; a missing graph is refused at write time.
    let mut both = onnx_meta();
    both.sttr = Bundle::load(&default_bundle_dir()).unwrap().meta.sttr;
    let err = Bundle::write(tempfile::tempdir().unwrap().path(), &both, &BTreeMap::new()).unwrap_err();
    assert!(
        err.to_string().contains("both a safetensors and an ONNX entry"),
        "{err}"
    );
    let err = Bundle::write(
        tempfile::tempdir().unwrap().path(),
        &onnx_meta(),
        &BTreeMap::new(),
    )
    .unwrap_err();
    assert!(err.to_string().contains("sttr.onnx"), "{err}");
}
