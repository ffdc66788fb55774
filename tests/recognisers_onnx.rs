//! ONNX Runtime runs the exported fixture models and agrees with PyTorch and with the candle-side
//! runtime to 1e-4. Needs ORT_DYLIB_PATH (`source .venv/diverlink.env`); without it the test fails.
#![cfg(feature = "onnx")]

use std::path::{Path, PathBuf};

use candle_core::{DType, Tensor};
use diverlink::Layout;
use diverlink::recognisers::onnx::OnnxSequence;
use diverlink::recognisers::torch_import::{self, ImportOptions};
use diverlink::recognisers::{Bundle, SequenceClassifier, SttrPreset};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/torch")
        .join(name)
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

fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0f32, f32::max)
}

#[test]
fn onnx_runtime_matches_pytorch_and_candle() {
    if std::env::var_os("ORT_DYLIB_PATH").is_none() {
        panic!(
            "ORT_DYLIB_PATH is not set: run `bash scripts/setup.sh && source .venv/diverlink.env` (CI sets it)"
        );
    }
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
}
