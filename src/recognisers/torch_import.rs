//! Import an ST-TR saved from the authors' PyTorch `ActionTransformer` (a state dict stored as
//! safetensors with PyTorch's parameter names) into a bundle, with its normalisation statistics.
//!
//! The number of classes comes from `fc_out.weight`, a final encoder norm from the presence of
//! `transformer_encoder.norm.*`; a `module.` prefix (DataParallel) is stripped; the positional-encoding
//! buffer, if saved, is checked against ours and then dropped.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::ModelKind;
use super::bundle::{Architecture, BundleMeta, ModelEntry};
use super::config::{SttrConfig, SttrPreset, positional_encoding};
use super::weights::{Weights, WeightsError};
use crate::gesture::Gesture;
use crate::keypoints::{Layout, Normaliser};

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
    let n = Normaliser { layout, mean, std };
    n.validate().map_err(|e| err(e.to_string()))?;
    Ok(n)
}

/// The imported weights keyed for [`super::Bundle::write`].
pub fn weights_map(w: Weights) -> BTreeMap<ModelKind, Weights> {
    BTreeMap::from([(ModelKind::Sttr, w)])
}
