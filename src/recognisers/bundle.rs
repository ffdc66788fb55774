//! Model bundles: a directory holding `bundle.json` (format version, architectures, feature layout,
//! classes and their kinds, normalisation statistics, calibration temperatures, training data summary and
//! seed, validation figures) and one safetensors file per model. Loading validates all of it.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::config::{ConfigError, LstmConfig, MlpConfig, SttrConfig};
use super::runtime::{LstmRunner, MlpRunner, SttrRunner};
use super::weights::{Weights, WeightsError};
use super::{FrameClassifier, ModelKind, SequenceClassifier};
use crate::gesture::{Gesture, Kind};
use crate::keypoints::normalise::NormaliseError;
use crate::keypoints::{Layout, Normaliser};

/// The metadata format this build reads and writes.
pub const FORMAT_VERSION: u32 = 1;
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
        "{path}: bundle format version {found} is not supported by this build (it reads version {FORMAT_VERSION})"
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
    #[error("cannot write bundle {path}: {reason}")]
    Write { path: PathBuf, reason: String },
}

/// Architecture of one model, tagged in the metadata by `"type"`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase")]
pub enum Architecture {
    Sttr(SttrConfig),
    Mlp(MlpConfig),
    Lstm(LstmConfig),
}

/// Accuracy figures measured on the validation split (carved from training data).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Validation {
    pub samples: usize,
    pub accuracy: f64,
    /// Mean cross-entropy of the calibrated probabilities.
    pub nll: f64,
    /// Epoch of the selected weights (best validation accuracy), 1-based.
    pub best_epoch: usize,
}

/// How a model was trained.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Training {
    pub seed: u64,
    pub epochs_run: usize,
    pub train_samples: usize,
    pub optimiser: String,
    pub lr: f64,
    pub batch: usize,
    pub schedule: String,
    pub label_smoothing: f64,
    pub augment: String,
    pub seconds: f64,
    /// Per-epoch log file inside the bundle (CSV), if kept.
    pub log: Option<String>,
}

/// One model of a bundle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelEntry {
    pub arch: Architecture,
    /// Safetensors file inside the bundle.
    pub weights: String,
    /// Output classes in logit order: the first 11 or all 12 of `Gesture::ALL`.
    pub classes: Vec<Gesture>,
    /// Calibration temperature (logits are divided by it before the softmax); 1.0 when not fitted.
    #[serde(default = "one")]
    pub temperature: f32,
    #[serde(default)]
    pub validation: Option<Validation>,
    /// Figures on the held-out test split, when training held one out.
    #[serde(default)]
    pub test: Option<Validation>,
    #[serde(default)]
    pub training: Option<Training>,
}

fn one() -> f32 {
    1.0
}

/// The data a bundle was trained on.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct DataSummary {
    /// Where the data came from, as given on the command line (relative when possible).
    pub source: String,
    pub clips: usize,
    pub recordings: usize,
    /// How validation data was carved from the training data.
    pub split: String,
    pub seed: u64,
    pub per_class: BTreeMap<String, usize>,
}

/// Everything in `bundle.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BundleMeta {
    pub format_version: u32,
    pub layout: Layout,
    pub window: usize,
    /// Kind of every class of the bundle (static hand shape or dynamic movement).
    pub kinds: BTreeMap<Gesture, Kind>,
    #[serde(default)]
    pub normaliser: Option<Normaliser>,
    #[serde(default)]
    pub sttr: Option<ModelEntry>,
    #[serde(default)]
    pub mlp: Option<ModelEntry>,
    #[serde(default)]
    pub lstm: Option<ModelEntry>,
    #[serde(default)]
    pub data: Option<DataSummary>,
    /// Free text: the command that made the bundle.
    #[serde(default)]
    pub created_by: String,
}

impl BundleMeta {
    /// Empty metadata for a layout and window, the kinds of all twelve classes filled in.
    pub fn new(layout: Layout, window: usize) -> BundleMeta {
        BundleMeta {
            format_version: FORMAT_VERSION,
            layout,
            window,
            kinds: Gesture::ALL.iter().map(|g| (*g, g.default_kind())).collect(),
            normaliser: None,
            sttr: None,
            mlp: None,
            lstm: None,
            data: None,
            created_by: String::new(),
        }
    }

    pub fn entry(&self, kind: ModelKind) -> Option<&ModelEntry> {
        match kind {
            ModelKind::Sttr => self.sttr.as_ref(),
            ModelKind::Mlp => self.mlp.as_ref(),
            ModelKind::Lstm => self.lstm.as_ref(),
        }
    }

    pub fn entry_mut(&mut self, kind: ModelKind) -> &mut Option<ModelEntry> {
        match kind {
            ModelKind::Sttr => &mut self.sttr,
            ModelKind::Mlp => &mut self.mlp,
            ModelKind::Lstm => &mut self.lstm,
        }
    }
}

/// A loaded, validated bundle. Runnable instances come fresh from [`Bundle::sttr`] and friends.
pub struct Bundle {
    pub dir: PathBuf,
    pub meta: BundleMeta,
    weights: BTreeMap<ModelKind, Weights>,
    sttr: Option<SttrRunner>,
    mlp: Option<MlpRunner>,
    lstm: Option<LstmRunner>,
    classes: Vec<Gesture>,
    hash: String,
}

/// `<crate root>/models/default`, the committed default bundle.
pub fn default_bundle_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("models")
        .join("default")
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

impl Bundle {
    /// Load and validate a bundle directory.
    pub fn load(dir: &Path) -> Result<Bundle, BundleError> {
        let meta_path = dir.join(META_FILE);
        let text = std::fs::read(&meta_path).map_err(|source| BundleError::NotABundle {
            dir: dir.to_path_buf(),
            file: META_FILE,
            source,
        })?;
        // The version first, so that a newer format is reported as such rather than as a parse error.
        #[derive(Deserialize)]
        struct Version {
            format_version: u32,
        }
        let version: Version = serde_json::from_slice(&text).map_err(|source| BundleError::Meta {
            path: meta_path.clone(),
            source,
        })?;
        if version.format_version != FORMAT_VERSION {
            return Err(BundleError::UnknownVersion {
                path: meta_path,
                found: version.format_version,
            });
        }
        let meta: BundleMeta = serde_json::from_slice(&text).map_err(|source| BundleError::Meta {
            path: meta_path.clone(),
            source,
        })?;
        let mut hasher = Sha256::new();
        hasher.update(&text);
        let mut weights = BTreeMap::new();
        for kind in ModelKind::ALL {
            if let Some(entry) = meta.entry(kind) {
                let path = dir.join(&entry.weights);
                let bytes = std::fs::read(&path).map_err(|source| WeightsError::Io {
                    path: path.clone(),
                    source,
                })?;
                hasher.update(&bytes);
                weights.insert(kind, Weights::from_bytes(&bytes, &path)?);
            }
        }
        let hash = hasher.finalize().iter().map(|b| format!("{b:02x}")).collect();
        Self::from_parts(dir, meta, weights, hash, &meta_path)
    }

    fn from_parts(
        dir: &Path,
        meta: BundleMeta,
        weights: BTreeMap<ModelKind, Weights>,
        hash: String,
        meta_path: &Path,
    ) -> Result<Bundle, BundleError> {
        let path = meta_path.to_path_buf();
        let expected = meta.layout.len();
        if let Some(n) = &meta.normaliser {
            if n.layout != meta.layout {
                return Err(BundleError::NormaliserLayout {
                    path,
                    found: n.layout.name(),
                    expected: meta.layout.name(),
                });
            }
            n.validate().map_err(|source| BundleError::Normaliser {
                path: path.clone(),
                source,
            })?;
        }
        let mut classes: Vec<Gesture> = Vec::new();
        let mut bundle = Bundle {
            dir: dir.to_path_buf(),
            meta: meta.clone(),
            weights: BTreeMap::new(),
            sttr: None,
            mlp: None,
            lstm: None,
            classes: Vec::new(),
            hash,
        };
        for kind in ModelKind::ALL {
            let Some(entry) = meta.entry(kind) else { continue };
            let features = features_of(&entry.arch);
            if features != expected {
                return Err(BundleError::FeatureMismatch {
                    path,
                    model: kind,
                    features,
                    layout: meta.layout.name(),
                    expected,
                });
            }
            let outputs = outputs_of(&entry.arch);
            if entry.classes.len() != outputs {
                return Err(BundleError::ClassCount {
                    path,
                    model: kind,
                    listed: entry.classes.len(),
                    outputs,
                });
            }
            if entry.classes.len() > Gesture::ALL.len()
                || entry.classes[..] != Gesture::ALL[..entry.classes.len()]
            {
                let names = |g: &[Gesture]| g.iter().map(|g| g.name()).collect::<Vec<_>>().join(",");
                return Err(BundleError::ClassOrder {
                    path,
                    model: kind,
                    n: entry.classes.len(),
                    order: names(&Gesture::ALL),
                    found: names(&entry.classes),
                });
            }
            if !(entry.temperature.is_finite() && entry.temperature > 0.0) {
                return Err(BundleError::Temperature {
                    path,
                    model: kind,
                    value: entry.temperature,
                });
            }
            let w = &weights[&kind];
            let cfg_err = |source| BundleError::Config {
                path: path.clone(),
                source,
            };
            let window_err = |found| BundleError::WindowMismatch {
                path: path.clone(),
                model: kind,
                found,
                expected: meta.window,
            };
            match (&entry.arch, kind) {
                (Architecture::Sttr(c), ModelKind::Sttr) => {
                    c.validate().map_err(cfg_err)?;
                    if c.window != meta.window {
                        return Err(window_err(c.window));
                    }
                    bundle.sttr = Some(SttrRunner::new(c, w)?);
                }
                (Architecture::Mlp(c), ModelKind::Mlp) => {
                    c.validate().map_err(cfg_err)?;
                    bundle.mlp = Some(MlpRunner::new(c, w)?);
                }
                (Architecture::Lstm(c), ModelKind::Lstm) => {
                    c.validate().map_err(cfg_err)?;
                    if c.window != meta.window {
                        return Err(window_err(c.window));
                    }
                    bundle.lstm = Some(LstmRunner::new(c, w)?);
                }
                _ => {
                    return Err(cfg_err(ConfigError {
                        model: "bundle",
                        reason: format!("the {kind} entry holds an architecture of another model"),
                    }));
                }
            }
            if entry.classes.len() > classes.len() {
                classes = entry.classes.clone();
            }
        }
        if classes.is_empty() {
            return Err(BundleError::Empty { path });
        }
        bundle.classes = classes;
        bundle.weights = weights;
        Ok(bundle)
    }

    /// Write a bundle: the weights of every model in `meta`, then `bundle.json`. The directory is created.
    pub fn write(
        dir: &Path,
        meta: &BundleMeta,
        weights: &BTreeMap<ModelKind, Weights>,
    ) -> Result<(), BundleError> {
        let werr = |reason: String| BundleError::Write {
            path: dir.to_path_buf(),
            reason,
        };
        std::fs::create_dir_all(dir).map_err(|e| werr(e.to_string()))?;
        for kind in ModelKind::ALL {
            if let Some(entry) = meta.entry(kind) {
                let w = weights
                    .get(&kind)
                    .ok_or_else(|| werr(format!("no weights given for the {kind}")))?;
                w.write(&dir.join(&entry.weights))?;
            }
        }
        let json = serde_json::to_string_pretty(meta).map_err(|e| werr(e.to_string()))?;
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
        self.meta.entry(kind).map(|e| e.classes.as_slice())
    }

    pub fn normaliser(&self) -> Option<&Normaliser> {
        self.meta.normaliser.as_ref()
    }

    pub fn has(&self, kind: ModelKind) -> bool {
        self.meta.entry(kind).is_some()
    }

    /// A fresh runnable ST-TR.
    pub fn sttr(&self) -> Option<Box<dyn SequenceClassifier>> {
        self.sttr
            .clone()
            .map(|r| Box::new(r) as Box<dyn SequenceClassifier>)
    }

    pub fn mlp(&self) -> Option<Box<dyn FrameClassifier>> {
        self.mlp.clone().map(|r| Box::new(r) as Box<dyn FrameClassifier>)
    }

    pub fn lstm(&self) -> Option<Box<dyn SequenceClassifier>> {
        self.lstm
            .clone()
            .map(|r| Box::new(r) as Box<dyn SequenceClassifier>)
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
        self.meta.entry(model).map(|e| e.temperature).unwrap_or(1.0)
    }

    /// The weights of a model, for the candle reference implementation.
    pub fn weights(&self, kind: ModelKind) -> Option<&Weights> {
        self.weights.get(&kind)
    }

    /// SHA-256 over the metadata and weight files, for reports.
    pub fn hash(&self) -> String {
        self.hash.clone()
    }
}
