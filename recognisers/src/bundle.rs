//! Model bundles: a directory holding `bundle.json` (format version, architectures, feature layout,
//! classes and their kinds, normalisation statistics, calibration temperatures, training data summary and
//! seed, validation figures) and one file per model: safetensors weights run by the built-in runtime, or
//! (format version 2) an ONNX graph run by ONNX Runtime (feature `onnx`). Loading validates all of it;
//! callers get trait objects and never see which backend runs a model.
//!
//! The metadata types and their format versions are in `bundle/meta.rs`, re-exported here; the checks on
//! the metadata that need no model file are in `bundle/check.rs` ([`BundleMeta::parse`]).

mod check;
mod meta;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

pub use self::meta::{
    Architecture, BundleMeta, DataSummary, FORMAT_VERSION, ModelEntry, ModelFormat, ModelRef,
    ONNX_FORMAT_VERSION, OnnxEntry, Training, Validation,
};
use super::config::ConfigError;
use super::runtime::{LstmRunner, MlpRunner, SttrRunner};
use super::weights::{Weights, WeightsError};
use super::{FrameClassifier, ModelKind, SequenceClassifier};
use diverlink_fsm::gesture::Gesture;
use diverlink_keypoints::normalise::NormaliseError;
use diverlink_keypoints::{Layout, Normaliser};

/// The metadata file inside a bundle directory.
pub const META_FILE: &str = "bundle.json";

/// Errors loading or writing a bundle. Each names the file and what was expected.
#[derive(Debug, thiserror::Error)]
pub enum BundleError {
    #[error("{dir} is not a model bundle: {file} is missing ({source})")]
    NotABundle {
        dir: PathBuf,
        file: &'static str,
        source: std::io::Error,
    },
    #[error("{path}: invalid bundle metadata: {source}")]
    Meta {
        path: PathBuf,
        source: serde_json::Error,
    },
    #[error(
        "{path}: bundle format version {found} is not supported by this build (it reads versions 1 to {FORMAT_VERSION})"
    )]
    UnknownVersion { path: PathBuf, found: u32 },
    #[error(
        "{path}: the {model} takes {features} features per frame, but the bundle's layout is {layout} ({expected} values)"
    )]
    FeatureMismatch {
        path: PathBuf,
        model: ModelKind,
        features: usize,
        layout: &'static str,
        expected: usize,
    },
    #[error("{path}: the {model} reads windows of {found} frames, the bundle's window is {expected}")]
    WindowMismatch {
        path: PathBuf,
        model: ModelKind,
        found: usize,
        expected: usize,
    },
    #[error("{path}: the {model} lists {listed} classes but outputs {outputs}")]
    ClassCount {
        path: PathBuf,
        model: ModelKind,
        listed: usize,
        outputs: usize,
    },
    #[error("{path}: the {model}'s classes must be the first {n} of {order} in that order, found {found}")]
    ClassOrder {
        path: PathBuf,
        model: ModelKind,
        n: usize,
        order: String,
        found: String,
    },
    #[error("{path}: the {model}'s calibration temperature {value} must be finite and positive")]
    Temperature {
        path: PathBuf,
        model: ModelKind,
        value: f32,
    },
    #[error("{path}: {source}")]
    Config { path: PathBuf, source: ConfigError },
    #[error("{path}: normalisation statistics: {source}")]
    Normaliser { path: PathBuf, source: NormaliseError },
    #[error("{path}: normalisation statistics are for the {found} layout, the bundle is {expected}")]
    NormaliserLayout {
        path: PathBuf,
        found: &'static str,
        expected: &'static str,
    },
    #[error("{path}: the bundle holds no model")]
    Empty { path: PathBuf },
    #[error(transparent)]
    Weights(#[from] WeightsError),
    #[error(
        "{path}: the {model} is an ONNX model, which needs format_version {ONNX_FORMAT_VERSION} or later; the \
         bundle says {found}"
    )]
    OnnxVersion {
        path: PathBuf,
        model: ModelKind,
        found: u32,
    },
    #[error("cannot read the {model}'s ONNX model {path}: {source}")]
    OnnxFile {
        path: PathBuf,
        model: ModelKind,
        source: std::io::Error,
    },
    #[error(
        "{path}: the {model} is an ONNX model, but this build has no ONNX Runtime; rebuild with \
         `--features onnx` (and set ORT_DYLIB_PATH)"
    )]
    OnnxDisabled { path: PathBuf, model: ModelKind },
    /// The graph does not fit the bundle or cannot run; `reason` names the file.
    #[error("the {model}: {reason}")]
    OnnxModel { model: ModelKind, reason: String },
    #[error("cannot write bundle {path}: {reason}")]
    Write { path: PathBuf, reason: String },
}

/// A loaded, validated bundle. Runnable instances come fresh from [`Bundle::sttr`] and friends.
pub struct Bundle {
    pub dir: PathBuf,
    pub meta: BundleMeta,
    weights: BTreeMap<ModelKind, Weights>,
    sttr: Option<SttrRunner>,
    mlp: Option<MlpRunner>,
    lstm: Option<LstmRunner>,
    #[cfg(feature = "onnx")]
    onnx: BTreeMap<ModelKind, super::onnx::OnnxModel>,
    classes: Vec<Gesture>,
    hash: String,
}

fn features_of(arch: &Architecture) -> usize {
    match arch {
        Architecture::Sttr(c) => c.features,
        Architecture::Mlp(c) => c.features,
        Architecture::Lstm(c) => c.features,
    }
}

fn outputs_of(arch: &Architecture) -> usize {
    match arch {
        Architecture::Sttr(c) => c.classes,
        Architecture::Mlp(c) => c.classes,
        Architecture::Lstm(c) => c.classes,
    }
}

/// Open and check an ONNX model against the bundle: input `(N, window, features)` for a sequence model
/// or `(N, features)` for the MLP, output `(N, classes)`; one intra-op thread (batch-1 latency).
#[cfg(feature = "onnx")]
fn open_onnx(
    kind: ModelKind,
    meta: &BundleMeta,
    file: &Path,
    bytes: Vec<u8>,
    classes: usize,
) -> Result<super::onnx::OnnxModel, BundleError> {
    use super::onnx::{OnnxError, OnnxInput, OnnxModel};
    let features = meta.layout.len();
    let input = match kind {
        ModelKind::Mlp => OnnxInput::Frame { features },
        ModelKind::Sttr | ModelKind::Lstm => OnnxInput::Window {
            window: meta.window,
            features,
        },
    };
    OnnxModel::from_bytes(file, bytes, meta.layout, input, classes, 1).map_err(|e| {
        let reason = match e {
            // These do not name the model's file; the others do.
            OnnxError::NoLibrary | OnnxError::Library { .. } => format!("{}: {e}", file.display()),
            e => e.to_string(),
        };
        BundleError::OnnxModel { model: kind, reason }
    })
}

impl Bundle {
    /// Load and validate a bundle directory.
    pub fn load(dir: &Path) -> Result<Bundle, BundleError> {
        let meta_path = dir.join(META_FILE);
        let text = std::fs::read(&meta_path).map_err(|source| BundleError::NotABundle {
            dir: dir.to_path_buf(),
            file: META_FILE,
            source,
        })?;
        let meta = BundleMeta::parse(&text, &meta_path)?;
        let mut hasher = Sha256::new();
        hasher.update(&text);
        let mut weights = BTreeMap::new();
        let mut graphs = BTreeMap::new();
        for kind in ModelKind::ALL {
            match meta.model(kind) {
                None => {}
                Some(ModelRef::Safetensors(entry)) => {
                    let path = dir.join(&entry.weights);
                    let bytes = std::fs::read(&path).map_err(|source| WeightsError::Io {
                        path: path.clone(),
                        source,
                    })?;
                    hasher.update(&bytes);
                    weights.insert(kind, Weights::from_bytes(&bytes, &path)?);
                }
                Some(ModelRef::Onnx(entry)) => {
                    let path = dir.join(&entry.file);
                    if !cfg!(feature = "onnx") {
                        return Err(BundleError::OnnxDisabled { path, model: kind });
                    }
                    let bytes = std::fs::read(&path).map_err(|source| BundleError::OnnxFile {
                        path: path.clone(),
                        model: kind,
                        source,
                    })?;
                    hasher.update(&bytes);
                    graphs.insert(kind, (path, bytes));
                }
            }
        }
        let hash = hasher.finalize().iter().map(|b| format!("{b:02x}")).collect();
        Self::from_parts(dir, meta, weights, graphs, hash, &meta_path)
    }

    fn from_parts(
        dir: &Path,
        meta: BundleMeta,
        weights: BTreeMap<ModelKind, Weights>,
        graphs: BTreeMap<ModelKind, (PathBuf, Vec<u8>)>,
        hash: String,
        meta_path: &Path,
    ) -> Result<Bundle, BundleError> {
        let mut bundle = Bundle {
            dir: dir.to_path_buf(),
            meta: meta.clone(),
            weights: BTreeMap::new(),
            sttr: None,
            mlp: None,
            lstm: None,
            #[cfg(feature = "onnx")]
            onnx: BTreeMap::new(),
            classes: Vec::new(),
            hash,
        };
        #[cfg(not(feature = "onnx"))]
        let _ = graphs;
        #[cfg(feature = "onnx")]
        let mut graphs = graphs;
        for kind in ModelKind::ALL {
            let Some(model) = meta.model(kind) else { continue };
            let entry = match model {
                ModelRef::Safetensors(entry) => entry,
                #[cfg(feature = "onnx")]
                ModelRef::Onnx(_) => {
                    let (file, bytes) = graphs.remove(&kind).ok_or_else(|| BundleError::OnnxModel {
                        model: kind,
                        reason: "its ONNX file was not read".into(),
                    })?;
                    bundle
                        .onnx
                        .insert(kind, open_onnx(kind, &meta, &file, bytes, model.classes().len())?);
                    continue;
                }
                #[cfg(not(feature = "onnx"))]
                ModelRef::Onnx(entry) => {
                    return Err(BundleError::OnnxDisabled {
                        path: dir.join(&entry.file),
                        model: kind,
                    });
                }
            };
            // The metadata checks (`check.rs`) ran in `BundleMeta::parse`: only the weights are new here.
            let w = &weights[&kind];
            match (&entry.arch, kind) {
                (Architecture::Sttr(c), ModelKind::Sttr) => bundle.sttr = Some(SttrRunner::new(c, w)?),
                (Architecture::Mlp(c), ModelKind::Mlp) => bundle.mlp = Some(MlpRunner::new(c, w)?),
                (Architecture::Lstm(c), ModelKind::Lstm) => bundle.lstm = Some(LstmRunner::new(c, w)?),
                _ => return Err(check::foreign_architecture(meta_path, kind)),
            }
        }
        bundle.classes = check::bundle_classes(&meta);
        bundle.weights = weights;
        Ok(bundle)
    }

    /// Write a bundle: the weights of every safetensors model in `meta`, then `bundle.json` (with the
    /// lowest format version that expresses it). The directory is created. ONNX models' files must be in
    /// `dir` already; [`Bundle::write_with_onnx`] copies them there.
    pub fn write(
        dir: &Path,
        meta: &BundleMeta,
        weights: &BTreeMap<ModelKind, Weights>,
    ) -> Result<(), BundleError> {
        Self::write_with_onnx(dir, meta, weights, &BTreeMap::new())
    }

    /// As [`Bundle::write`], first copying each ONNX model's graph from `graphs` (source paths by model)
    /// to its entry's file in `dir`.
    pub fn write_with_onnx(
        dir: &Path,
        meta: &BundleMeta,
        weights: &BTreeMap<ModelKind, Weights>,
        graphs: &BTreeMap<ModelKind, PathBuf>,
    ) -> Result<(), BundleError> {
        let werr = |reason: String| BundleError::Write {
            path: dir.to_path_buf(),
            reason,
        };
        std::fs::create_dir_all(dir).map_err(|e| werr(e.to_string()))?;
        for kind in ModelKind::ALL {
            match (meta.entry(kind), meta.onnx.get(&kind)) {
                (Some(_), Some(_)) => {
                    return Err(werr(format!(
                        "the {kind} has both a safetensors and an ONNX entry; a model has one"
                    )));
                }
                (Some(entry), None) => {
                    let w = weights
                        .get(&kind)
                        .ok_or_else(|| werr(format!("no weights given for the {kind}")))?;
                    w.write(&dir.join(&entry.weights))?;
                }
                (None, Some(entry)) => {
                    let to = dir.join(&entry.file);
                    let same = |from: &Path| matches!((from.canonicalize(), to.canonicalize()), (Ok(a), Ok(b)) if a == b);
                    match graphs.get(&kind) {
                        // Copying a file onto itself would truncate it.
                        Some(from) if same(from) => {}
                        Some(from) => {
                            std::fs::copy(from, &to).map_err(|e| {
                                werr(format!("copying {} to {}: {e}", from.display(), to.display()))
                            })?;
                        }
                        None if to.is_file() => {}
                        None => {
                            return Err(werr(format!(
                                "the {kind}'s ONNX file {} is neither in the bundle nor given",
                                entry.file
                            )));
                        }
                    }
                }
                (None, None) => {}
            }
        }
        let mut meta = meta.clone();
        meta.format_version = meta.required_version();
        let json = serde_json::to_string_pretty(&meta).map_err(|e| werr(e.to_string()))?;
        std::fs::write(dir.join(META_FILE), json + "\n").map_err(|e| werr(e.to_string()))
    }

    pub fn layout(&self) -> Layout {
        self.meta.layout
    }

    pub fn window_len(&self) -> usize {
        self.meta.window
    }

    /// The classes of the bundle in logit order (the longest class list of its models).
    pub fn classes(&self) -> &[Gesture] {
        &self.classes
    }

    /// The output classes of one model.
    pub fn model_classes(&self, kind: ModelKind) -> Option<&[Gesture]> {
        self.meta.model(kind).map(ModelRef::classes)
    }

    /// How a model is stored (and so which backend runs it).
    pub fn format(&self, kind: ModelKind) -> Option<ModelFormat> {
        self.meta.model(kind).map(ModelRef::format)
    }

    pub fn normaliser(&self) -> Option<&Normaliser> {
        self.meta.normaliser.as_ref()
    }

    pub fn has(&self, kind: ModelKind) -> bool {
        self.meta.model(kind).is_some()
    }

    /// A fresh runnable ONNX sequence model of this kind, if the bundle stores it as ONNX.
    fn onnx_sequence(&self, _kind: ModelKind) -> Option<Box<dyn SequenceClassifier>> {
        #[cfg(feature = "onnx")]
        if let Some(m) = self.onnx.get(&_kind) {
            return m.sequence().map(|s| Box::new(s) as Box<dyn SequenceClassifier>);
        }
        None
    }

    /// A fresh runnable ST-TR (whatever its format).
    pub fn sttr(&self) -> Option<Box<dyn SequenceClassifier>> {
        self.onnx_sequence(ModelKind::Sttr).or_else(|| {
            self.sttr
                .clone()
                .map(|r| Box::new(r) as Box<dyn SequenceClassifier>)
        })
    }

    /// A fresh runnable MLP (whatever its format).
    pub fn mlp(&self) -> Option<Box<dyn FrameClassifier>> {
        #[cfg(feature = "onnx")]
        if let Some(m) = self.onnx.get(&ModelKind::Mlp) {
            return m.frame().map(|f| Box::new(f) as Box<dyn FrameClassifier>);
        }
        self.mlp.clone().map(|r| Box::new(r) as Box<dyn FrameClassifier>)
    }

    /// A fresh runnable LSTM (whatever its format).
    pub fn lstm(&self) -> Option<Box<dyn SequenceClassifier>> {
        self.onnx_sequence(ModelKind::Lstm).or_else(|| {
            self.lstm
                .clone()
                .map(|r| Box::new(r) as Box<dyn SequenceClassifier>)
        })
    }

    /// The sequence model of this kind (ST-TR or LSTM).
    pub fn sequence(&self, kind: ModelKind) -> Option<Box<dyn SequenceClassifier>> {
        match kind {
            ModelKind::Sttr => self.sttr(),
            ModelKind::Lstm => self.lstm(),
            ModelKind::Mlp => None,
        }
    }

    /// Calibration temperature of a model; 1.0 when not fitted or absent.
    pub fn temperature(&self, model: ModelKind) -> f32 {
        self.meta.model(model).map(ModelRef::temperature).unwrap_or(1.0)
    }

    /// The weights of a safetensors model, for the candle reference implementation (`None` for ONNX).
    pub fn weights(&self, kind: ModelKind) -> Option<&Weights> {
        self.weights.get(&kind)
    }

    /// SHA-256 over the metadata and weight files, for reports.
    pub fn hash(&self) -> String {
        self.hash.clone()
    }
}
