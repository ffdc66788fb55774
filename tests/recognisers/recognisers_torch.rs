//! Parity with PyTorch: the committed fixtures (scripts/make_torch_fixture.py) hold random non-default
//! weights of the authors' ActionTransformer for each preset, inputs and PyTorch's logits.

use std::path::{Path, PathBuf};

use candle_core::{DType, Device, Tensor};
use candle_nn::VarBuilder;
use diverlink::recognisers::bundle::Architecture;
use diverlink::recognisers::sttr::{self, Sttr};
use diverlink::recognisers::torch_import::{self, ImportError, ImportOptions};
use diverlink::recognisers::weights::WeightsError;
use diverlink::recognisers::{Bundle, SttrPreset};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/torch")
        .join(name)
}

fn npy(path: &Path) -> (Vec<f32>, Vec<usize>) {
    let t = Tensor::read_npy(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let dims = t.dims().to_vec();
    (
        t.to_dtype(DType::F32)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1()
            .unwrap(),
        dims,
    )
}

fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0f32, f32::max)
}

const CASES: [(SttrPreset, &str, usize); 3] = [
    (SttrPreset::Paper, "paper", 225),
    (SttrPreset::AuthorsDemo, "authors-demo", 126),
    (SttrPreset::Authors4enc, "authors-4enc", 225),
];

#[test]
fn imported_bundles_match_pytorch_logits() {
    for (preset, name, features) in CASES {
        let opts = ImportOptions {
            preset,
            features,
            window: 60,
        };
        let (meta, w) =
            torch_import::import_sttr(&fixture(&format!("{name}.safetensors")), &opts, None).unwrap();
        let dir = tempfile::tempdir().unwrap();
        Bundle::write(dir.path(), &meta, &torch_import::weights_map(w)).unwrap();
        let bundle = Bundle::load(dir.path()).unwrap();
        let (x, shape) = npy(&fixture(&format!("{name}.input.npy")));
        let (want, _) = npy(&fixture(&format!("{name}.logits.npy")));
        assert_eq!(shape[1..], [60, features]);

        // The batch-1 runtime.
        let mut model = bundle.sttr().unwrap();
        let c = model.num_classes();
        let mut got = vec![0f32; shape[0] * c];
        for (xi, oi) in x.chunks_exact(60 * features).zip(got.chunks_exact_mut(c)) {
            model.logits_into(xi, oi).unwrap();
        }
        let d = max_diff(&got, &want);
        assert!(d < 1e-4, "{name}: runtime vs PyTorch max |diff| {d}");

        // The candle reference, from the same weights.
        let Some(Architecture::Sttr(cfg)) = bundle.meta.sttr.as_ref().map(|e| e.arch.clone()) else {
            panic!()
        };
        let tensors = bundle
            .weights(diverlink::recognisers::ModelKind::Sttr)
            .unwrap()
            .to_candle(&Device::Cpu)
            .unwrap();
        let reference = Sttr::new(&cfg, VarBuilder::from_tensors(tensors, DType::F32, &Device::Cpu)).unwrap();
        let got = sttr::logits(&reference, &x, shape[0], &Device::Cpu).unwrap();
        let d = max_diff(&got, &want);
        assert!(d < 1e-4, "{name}: candle vs PyTorch max |diff| {d}");
    }
}

#[test]
fn wrong_preset_or_features_is_a_clear_error() {
    let paper = fixture("paper.safetensors");
    let opts = ImportOptions {
        preset: SttrPreset::AuthorsDemo,
        features: 225,
        window: 60,
    };
    let err = torch_import::import_sttr(&paper, &opts, None).unwrap_err();
    assert!(
        matches!(err, ImportError::Weights(WeightsError::Unexpected { .. })),
        "{err}"
    );
    assert!(err.to_string().contains("transformer_encoder.layers.1"), "{err}");
    let opts = ImportOptions {
        preset: SttrPreset::Paper,
        features: 126,
        window: 60,
    };
    let err = torch_import::import_sttr(&paper, &opts, None).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("input_proj.weight") && msg.contains("[64, 225]") && msg.contains("[64, 126]"),
        "{msg}"
    );
}

#[test]
fn normalisation_statistics_are_imported() {
    let n = torch_import::read_norm_npz(&fixture("norm.npz"), diverlink::Layout::Holistic).unwrap();
    assert_eq!(n.mean.len(), 225);
    assert!(n.std.iter().all(|s| *s >= 0.05 && *s <= 0.3));
    assert!(torch_import::read_norm_npz(&fixture("norm.npz"), diverlink::Layout::Hands).is_err());
}
