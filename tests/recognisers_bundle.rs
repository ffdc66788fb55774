//! The committed default bundle loads and runs; a corrupt bundle is refused with a clear error.

use std::path::Path;

use diverlink::recognisers::weights::Weights;
use diverlink::recognisers::{Bundle, BundleError, ModelKind, default_bundle_dir};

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
}
