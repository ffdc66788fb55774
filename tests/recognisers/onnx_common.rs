//! Helpers shared by the recognisers_onnx* integration tests: the PyTorch/ONNX fixtures, running the
//! binary, and the reference safetensors and ONNX bundles built from the same fixture weights.
#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use candle_core::{DType, Tensor};
use diverlink::Layout;
use diverlink::gesture::Gesture;
use diverlink::recognisers::bundle::{Architecture, ModelEntry, OnnxEntry};
use diverlink::recognisers::torch_import::{self, ImportOptions, OnnxImportOptions};
use diverlink::recognisers::weights::Weights;
use diverlink::recognisers::{
    Bundle, FrameClassifier, MlpConfig, ModelKind, RecogniserError, SequenceClassifier, SttrPreset,
};

pub fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/torch")
        .join(name)
}

pub fn require_ort() {
    if std::env::var_os("ORT_DYLIB_PATH").is_none() {
        panic!(
            "ORT_DYLIB_PATH is not set: run `bash scripts/setup.sh && source .venv/diverlink.env` (CI sets it)"
        );
    }
}

pub fn npy(path: &Path) -> Vec<f32> {
    Tensor::read_npy(path)
        .unwrap()
        .to_dtype(DType::F32)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1()
        .unwrap()
}

/// Logits of every `per`-value row of `x` through `logits_into` (a model's batch-1 call), `c` per row.
fn run_rows(
    x: &[f32],
    per: usize,
    c: usize,
    mut logits_into: impl FnMut(&[f32], &mut [f32]) -> Result<(), RecogniserError>,
) -> Vec<f32> {
    let mut out = vec![0f32; x.len() / per * c];
    for (xi, oi) in x.chunks_exact(per).zip(out.chunks_exact_mut(c)) {
        logits_into(xi, oi).unwrap();
    }
    out
}

pub fn run_all(model: &mut dyn SequenceClassifier, x: &[f32]) -> Vec<f32> {
    let (per, c) = (model.window_len() * model.layout().len(), model.num_classes());
    run_rows(x, per, c, |xi, oi| model.logits_into(xi, oi))
}

pub fn run_frames(model: &mut dyn FrameClassifier, x: &[f32]) -> Vec<f32> {
    let (per, c) = (model.layout().len(), model.num_classes());
    run_rows(x, per, c, |xi, oi| model.logits_into(xi, oi))
}

pub fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0f32, f32::max)
}

pub fn diverlink(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_diverlink"))
        .args(args)
        .output()
        .expect("run diverlink")
}

pub fn ok(out: Output) -> Output {
    assert!(
        out.status.success(),
        "diverlink failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

pub fn failed(out: Output) -> String {
    assert!(!out.status.success(), "diverlink should have failed");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The paper ST-TR (225 features, 11 classes) and the 12-class MLP as safetensors, with the fixture's
/// normalisation: the reference bundle.
pub fn candle_bundle(dir: &Path) {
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
pub fn onnx_bundle(dir: &Path) {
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
