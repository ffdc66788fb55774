//! Import models made in PyTorch into a bundle, with their normalisation statistics:
//!
//! - an ST-TR saved from the authors' `ActionTransformer` (a state dict stored as safetensors with
//!   PyTorch's parameter names), run by the built-in runtime ([`import_sttr`]). The number of classes comes
//!   from `fc_out.weight`, a final encoder norm from the presence of `transformer_encoder.norm.*`; a
//!   `module.` prefix (DataParallel) is stripped; the positional-encoding buffer, if saved, is checked
//!   against ours and then dropped.
//! - any classifier exported to ONNX (`torch.onnx.export`: an ST-TR or LSTM over `(N, T, F)` windows, or
//!   a per-frame MLP over `(N, F)`), run by ONNX Runtime ([`import_onnx`], feature `onnx` to check it).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::ModelKind;
use super::bundle::{Architecture, BundleMeta, ModelEntry, OnnxEntry};
use super::config::{SttrConfig, SttrPreset, positional_encoding};
use super::weights::{Weights, WeightsError};
use diverlink_fsm::gesture::Gesture;
use diverlink_keypoints::{Layout, Normaliser};

#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    #[error(transparent)]
    Weights(#[from] WeightsError),
    #[error("{path}: no fc_out.weight of shape (classes, d_model); is this an ActionTransformer state dict?")]
    NoHead { path: PathBuf },
    #[error("{path}: the model has {found} classes; an SDG11 model has 11 (or 12 with None)")]
    Classes { path: PathBuf, found: usize },
    #[error("{features} features per frame is neither holistic (225) nor hands (126)")]
    Features { features: usize },
    #[error("{path}: the saved positional encoding {name} differs from the sinusoidal one by {diff}")]
    PositionalEncoding { path: PathBuf, name: String, diff: f32 },
    #[error("cannot read normalisation statistics {path}: {reason}")]
    Norm { path: PathBuf, reason: String },
    /// The ONNX model cannot be opened or does not fit; the message names the file.
    #[error("{0}")]
    Onnx(String),
    #[error(
        "{path}: checking an ONNX model needs ONNX Runtime; rebuild with `--features onnx` (and set \
         ORT_DYLIB_PATH)"
    )]
    OnnxDisabled { path: PathBuf },
    #[error("--temperature {value} must be finite and positive")]
    Temperature { value: f32 },
    #[error("cannot add the model to {path}: {reason}")]
    Merge { path: PathBuf, reason: String },
}

/// What to import.
#[derive(Debug, Clone)]
pub struct ImportOptions {
    pub preset: SttrPreset,
    pub features: usize,
    pub window: usize,
}

fn is_pe_buffer(name: &str) -> bool {
    name == "pe" || name.ends_with(".pe")
}

/// Read a state dict and turn it into a bundle's metadata and weights (the caller writes them).
pub fn import_sttr(
    path: &Path,
    opts: &ImportOptions,
    norm: Option<Normaliser>,
) -> Result<(BundleMeta, Weights), ImportError> {
    let layout = Layout::from_len(opts.features).ok_or(ImportError::Features {
        features: opts.features,
    })?;
    let mut w = Weights::read(path)?;
    if w.names().all(|n| n.starts_with("module.")) {
        w = w.strip_prefix("module.");
    }
    let head = if w.contains("fc_out.weight") {
        w.get("fc_out.weight").len()
    } else {
        0
    };
    let mut cfg: SttrConfig = opts.preset.config(opts.features, opts.window, 11);
    if head == 0 || head % cfg.d_model != 0 {
        return Err(ImportError::NoHead { path: path.into() });
    }
    cfg.classes = head / cfg.d_model;
    if !(cfg.classes == 11 || cfg.classes == 12) {
        return Err(ImportError::Classes {
            path: path.into(),
            found: cfg.classes,
        });
    }
    cfg.final_norm = w.contains("transformer_encoder.norm.weight");
    let pe_names: Vec<String> = w
        .names()
        .filter(|n| is_pe_buffer(n))
        .map(str::to_string)
        .collect();
    for name in pe_names {
        let (_, values) = w.remove(&name).expect("listed");
        let d = cfg.d_model;
        let rows = values.len() / d;
        let ours = positional_encoding(rows, d);
        let diff = values
            .iter()
            .zip(&ours)
            .map(|(a, b)| (a - b).abs())
            .fold(0f32, f32::max);
        if diff > 1e-4 {
            return Err(ImportError::PositionalEncoding {
                path: path.into(),
                name,
                diff,
            });
        }
    }
    w.check(
        &cfg.params(),
        &format!("{} ST-TR preset", opts.preset.name()),
        |_| false,
    )?;
    let mut meta = BundleMeta::new(layout, opts.window);
    meta.normaliser = norm;
    meta.created_by = format!("import-torch {} (preset {})", path.display(), opts.preset.name());
    meta.sttr = Some(ModelEntry {
        arch: Architecture::Sttr(cfg.clone()),
        weights: "sttr.safetensors".into(),
        classes: Gesture::ALL[..cfg.classes].to_vec(),
        temperature: 1.0,
        validation: None,
        test: None,
        training: None,
    });
    Ok((meta, w))
}

/// Read `mu` / `std` (or `mean` / `std`) from an `.npz`, any shape with `features` values.
pub fn read_norm_npz(path: &Path, layout: Layout) -> Result<Normaliser, ImportError> {
    let err = |reason: String| ImportError::Norm {
        path: path.into(),
        reason,
    };
    let arrays = candle_core::Tensor::read_npz(path).map_err(|e| err(e.to_string()))?;
    let map: BTreeMap<String, candle_core::Tensor> = arrays.into_iter().collect();
    let get = |names: &[&str]| -> Result<Vec<f32>, ImportError> {
        let t = names.iter().find_map(|n| map.get(*n)).ok_or_else(|| {
            err(format!(
                "no array named {}; found {:?}",
                names.join(" or "),
                map.keys().collect::<Vec<_>>()
            ))
        })?;
        t.to_dtype(candle_core::DType::F32)
            .and_then(|t| t.flatten_all())
            .and_then(|t| t.to_vec1::<f32>())
            .map_err(|e| err(e.to_string()))
    };
    let mean = get(&["mu", "mean"])?;
    let std = get(&["std", "sigma"])?;
    // The authors standardise raw image coordinates: the identity's other settings.
    let n = Normaliser {
        mean,
        std,
        ..Normaliser::identity(layout)
    };
    n.validate().map_err(|e| err(e.to_string()))?;
    Ok(n)
}

/// What to import from an ONNX file.
#[derive(Debug, Clone)]
pub struct OnnxImportOptions {
    /// Which slot of the bundle the model fills: a sequence model (ST-TR, LSTM) or the per-frame MLP.
    pub kind: ModelKind,
    pub features: usize,
    pub window: usize,
    /// Output classes (11 or 12); `None` takes them from the graph's output width.
    pub classes: Option<usize>,
    /// Calibration temperature to record (1.0 when not fitted).
    pub temperature: f32,
}

/// Check an exported ONNX classifier against the layout, window and classes, and make the bundle
/// metadata for it; the caller writes it with [`super::Bundle::write_with_onnx`] and [`onnx_graphs`].
/// The model's file in the bundle is `<kind>.onnx`.
pub fn import_onnx(
    path: &Path,
    opts: &OnnxImportOptions,
    norm: Option<Normaliser>,
) -> Result<BundleMeta, ImportError> {
    let layout = Layout::from_len(opts.features).ok_or(ImportError::Features {
        features: opts.features,
    })?;
    if !(opts.temperature.is_finite() && opts.temperature > 0.0) {
        return Err(ImportError::Temperature {
            value: opts.temperature,
        });
    }
    let classes = check_onnx(path, opts, layout)?;
    if !(classes == 11 || classes == 12) {
        return Err(ImportError::Classes {
            path: path.into(),
            found: classes,
        });
    }
    let mut meta = BundleMeta::new(layout, opts.window);
    meta.normaliser = norm;
    meta.created_by = format!("import-onnx {} (as the {})", path.display(), opts.kind.name());
    meta.onnx.insert(
        opts.kind,
        OnnxEntry {
            file: format!("{}.onnx", opts.kind.name()),
            classes: Gesture::ALL[..classes].to_vec(),
            temperature: opts.temperature,
            source: path.display().to_string(),
            validation: None,
            test: None,
        },
    );
    Ok(meta)
}

/// Put the ONNX model imported by [`import_onnx`] into the metadata of the existing bundle at `dir`,
/// replacing that model's entry of either format. The layout and window must agree; the bundle keeps
/// its normalisation statistics.
pub fn merge_onnx(dir: &Path, into: &BundleMeta, imported: BundleMeta) -> Result<BundleMeta, ImportError> {
    let merr = |reason: String| ImportError::Merge {
        path: dir.into(),
        reason,
    };
    if (imported.layout, imported.window) != (into.layout, into.window) {
        return Err(merr(format!(
            "the model reads the {} layout and {}-frame windows, the bundle is {} with {}-frame windows",
            imported.layout.name(),
            imported.window,
            into.layout.name(),
            into.window
        )));
    }
    if imported.normaliser.is_some() {
        return Err(merr(
            "the bundle keeps its own normalisation statistics; give none for the added model".into(),
        ));
    }
    let mut meta = into.clone();
    for (kind, entry) in imported.onnx {
        *meta.entry_mut(kind) = None;
        meta.onnx.insert(kind, entry);
    }
    meta.created_by = if into.created_by.is_empty() {
        imported.created_by
    } else {
        format!("{}; {}", into.created_by, imported.created_by)
    };
    Ok(meta)
}

/// Open the graph with ONNX Runtime and check its shapes; the number of classes it outputs.
#[cfg(feature = "onnx")]
fn check_onnx(path: &Path, opts: &OnnxImportOptions, layout: Layout) -> Result<usize, ImportError> {
    use super::onnx::{OnnxInput, OnnxModel, output_width};
    let onnx = |e: super::onnx::OnnxError| ImportError::Onnx(e.to_string());
    let classes = match opts.classes {
        Some(c) => c,
        None => output_width(path).map_err(onnx)?.ok_or_else(|| {
            ImportError::Onnx(format!(
                "{}: the graph's output width is not fixed; give the number of classes",
                path.display()
            ))
        })?,
    };
    let input = match opts.kind {
        ModelKind::Mlp => OnnxInput::Frame {
            features: opts.features,
        },
        ModelKind::Sttr | ModelKind::Lstm => OnnxInput::Window {
            window: opts.window,
            features: opts.features,
        },
    };
    OnnxModel::open(path, layout, input, classes, 1).map_err(onnx)?;
    Ok(classes)
}

#[cfg(not(feature = "onnx"))]
fn check_onnx(path: &Path, _opts: &OnnxImportOptions, _layout: Layout) -> Result<usize, ImportError> {
    Err(ImportError::OnnxDisabled { path: path.into() })
}

/// The source graph of an ONNX import keyed for [`super::Bundle::write_with_onnx`].
pub fn onnx_graphs(kind: ModelKind, path: &Path) -> BTreeMap<ModelKind, PathBuf> {
    BTreeMap::from([(kind, path.to_path_buf())])
}

/// The imported weights keyed for [`super::Bundle::write`].
pub fn weights_map(w: Weights) -> BTreeMap<ModelKind, Weights> {
    BTreeMap::from([(ModelKind::Sttr, w)])
}
