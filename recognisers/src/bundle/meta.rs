//! What `bundle.json` holds: the metadata types, and how entries of either model format are stored.
//!
//! Format versions: 1 holds safetensors models only; 2 adds model entries with `"format": "onnx"`. A
//! bundle is written with the lowest version that expresses it, so a bundle without ONNX models stays
//! readable by builds that know only version 1.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::super::ModelKind;
use super::super::config::{LstmConfig, MlpConfig, SttrConfig};
use diverlink_fsm::gesture::{Gesture, Kind};
use diverlink_keypoints::{Layout, Normaliser};

/// The newest metadata format this build reads and writes (it reads every version from 1).
pub const FORMAT_VERSION: u32 = 2;
/// The first format version with ONNX model entries.
pub const ONNX_FORMAT_VERSION: u32 = 2;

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
    /// Samples of the last epoch: clips and idle windows (sequence models) or frames (the MLP).
    pub train_samples: usize,
    pub optimiser: String,
    pub lr: f64,
    pub batch: usize,
    pub schedule: String,
    pub label_smoothing: f64,
    /// Horizon of the weight average that was validated and kept, in epochs; absent: the raw weights.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ema_epochs: Option<f64>,
    pub augment: String,
    pub seconds: f64,
    /// Per-epoch log file inside the bundle (CSV), if kept.
    pub log: Option<String>,
    /// The None samples built from the clips (`train::data::ClipNegatives`) and their share of the
    /// last epoch's samples; absent when none were built.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub negatives: Option<String>,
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

/// One model of a bundle stored as an ONNX graph (format version 2), written in `bundle.json` as
/// `"format": "onnx"` plus these fields. Its input must be `(N, window, features)` for a sequence model,
/// `(N, features)` for the MLP, with the bundle's layout and window; its first output `(N, classes)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OnnxEntry {
    /// ONNX file inside the bundle.
    pub file: String,
    /// Output classes in logit order: the first 11 or all 12 of `Gesture::ALL`.
    pub classes: Vec<Gesture>,
    /// Calibration temperature (logits are divided by it before the softmax); 1.0 when not fitted.
    #[serde(default = "one")]
    pub temperature: f32,
    /// Where the graph came from (free text, e.g. the exporting tool or the original file).
    #[serde(default)]
    pub source: String,
    #[serde(default)]
    pub validation: Option<Validation>,
    #[serde(default)]
    pub test: Option<Validation>,
}

/// How a model of a bundle is stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ModelFormat {
    /// Named weights run by the built-in runtime (and candle).
    Safetensors,
    /// An ONNX graph run by ONNX Runtime (feature `onnx`).
    Onnx,
}

impl ModelFormat {
    pub fn name(self) -> &'static str {
        match self {
            ModelFormat::Safetensors => "safetensors",
            ModelFormat::Onnx => "onnx",
        }
    }
}

/// One model entry of either format.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ModelRef<'a> {
    Safetensors(&'a ModelEntry),
    Onnx(&'a OnnxEntry),
}

impl<'a> ModelRef<'a> {
    pub fn format(self) -> ModelFormat {
        match self {
            ModelRef::Safetensors(_) => ModelFormat::Safetensors,
            ModelRef::Onnx(_) => ModelFormat::Onnx,
        }
    }

    /// The model's file inside the bundle.
    pub fn file(self) -> &'a str {
        match self {
            ModelRef::Safetensors(e) => &e.weights,
            ModelRef::Onnx(e) => &e.file,
        }
    }

    pub fn classes(self) -> &'a [Gesture] {
        match self {
            ModelRef::Safetensors(e) => &e.classes,
            ModelRef::Onnx(e) => &e.classes,
        }
    }

    pub fn temperature(self) -> f32 {
        match self {
            ModelRef::Safetensors(e) => e.temperature,
            ModelRef::Onnx(e) => e.temperature,
        }
    }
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

/// Everything in `bundle.json`. A model kind has a safetensors entry (`sttr`, `mlp`, `lstm`) or an ONNX
/// entry (`onnx`), not both; in the file both kinds of entry sit under the model's key.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(from = "StoredMeta", into = "StoredMeta")]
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
    /// Models stored as ONNX graphs.
    #[serde(default)]
    pub onnx: BTreeMap<ModelKind, OnnxEntry>,
}

/// `bundle.json` as stored: each model's entry, of either format, under its kind's key. Field order and
/// the safetensors entries are exactly those of format version 1.
#[derive(Serialize, Deserialize)]
struct StoredMeta {
    format_version: u32,
    layout: Layout,
    window: usize,
    kinds: BTreeMap<Gesture, Kind>,
    #[serde(default)]
    normaliser: Option<Normaliser>,
    #[serde(default)]
    sttr: Option<StoredEntry>,
    #[serde(default)]
    mlp: Option<StoredEntry>,
    #[serde(default)]
    lstm: Option<StoredEntry>,
    #[serde(default)]
    data: Option<DataSummary>,
    #[serde(default)]
    created_by: String,
}

/// A model entry in the file: `"format"` absent or `"safetensors"`, or `"onnx"`.
enum StoredEntry {
    // Boxed: the entry's training record dwarfs the ONNX variant.
    Safetensors(Box<ModelEntry>),
    Onnx(OnnxEntry),
}

impl Serialize for StoredEntry {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        #[derive(Serialize)]
        struct Tagged<'a> {
            format: ModelFormat,
            #[serde(flatten)]
            entry: &'a OnnxEntry,
        }
        match self {
            // Untagged, as in format version 1.
            StoredEntry::Safetensors(e) => e.serialize(s),
            StoredEntry::Onnx(e) => Tagged {
                format: ModelFormat::Onnx,
                entry: e,
            }
            .serialize(s),
        }
    }
}

impl<'de> Deserialize<'de> for StoredEntry {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        let mut v = serde_json::Value::deserialize(d)?;
        let format = match v.as_object_mut().and_then(|o| o.remove("format")) {
            None => ModelFormat::Safetensors,
            Some(f) => serde_json::from_value(f.clone()).map_err(|_| {
                D::Error::custom(format!(
                    "unknown model format {f}: expected \"safetensors\" or \"onnx\""
                ))
            })?,
        };
        match format {
            ModelFormat::Safetensors => serde_json::from_value::<ModelEntry>(v)
                .map(|e| StoredEntry::Safetensors(Box::new(e)))
                .map_err(|e| D::Error::custom(format!("safetensors model entry: {e}"))),
            ModelFormat::Onnx => serde_json::from_value(v)
                .map(StoredEntry::Onnx)
                .map_err(|e| D::Error::custom(format!("onnx model entry: {e}"))),
        }
    }
}

impl From<StoredMeta> for BundleMeta {
    fn from(s: StoredMeta) -> BundleMeta {
        let mut onnx = BTreeMap::new();
        let mut split = |kind: ModelKind, e: Option<StoredEntry>| match e {
            Some(StoredEntry::Safetensors(e)) => Some(*e),
            Some(StoredEntry::Onnx(e)) => {
                onnx.insert(kind, e);
                None
            }
            None => None,
        };
        let sttr = split(ModelKind::Sttr, s.sttr);
        let mlp = split(ModelKind::Mlp, s.mlp);
        let lstm = split(ModelKind::Lstm, s.lstm);
        BundleMeta {
            format_version: s.format_version,
            layout: s.layout,
            window: s.window,
            kinds: s.kinds,
            normaliser: s.normaliser,
            sttr,
            mlp,
            lstm,
            data: s.data,
            created_by: s.created_by,
            onnx,
        }
    }
}

impl From<BundleMeta> for StoredMeta {
    fn from(mut m: BundleMeta) -> StoredMeta {
        // A kind with both entries is refused by `Bundle::write`; here the safetensors one wins.
        let mut join = |kind: ModelKind, e: Option<ModelEntry>| {
            e.map(|e| StoredEntry::Safetensors(Box::new(e)))
                .or_else(|| m.onnx.remove(&kind).map(StoredEntry::Onnx))
        };
        let sttr = join(ModelKind::Sttr, m.sttr);
        let mlp = join(ModelKind::Mlp, m.mlp);
        let lstm = join(ModelKind::Lstm, m.lstm);
        StoredMeta {
            format_version: m.format_version,
            layout: m.layout,
            window: m.window,
            kinds: m.kinds,
            normaliser: m.normaliser,
            sttr,
            mlp,
            lstm,
            data: m.data,
            created_by: m.created_by,
        }
    }
}

impl BundleMeta {
    /// Empty metadata for a layout and window, the kinds of all twelve classes filled in.
    pub fn new(layout: Layout, window: usize) -> BundleMeta {
        BundleMeta {
            format_version: 1,
            layout,
            window,
            kinds: Gesture::ALL.iter().map(|g| (*g, g.default_kind())).collect(),
            normaliser: None,
            sttr: None,
            mlp: None,
            lstm: None,
            data: None,
            created_by: String::new(),
            onnx: BTreeMap::new(),
        }
    }

    /// The lowest format version that expresses this metadata: 1, or 2 with ONNX models.
    pub fn required_version(&self) -> u32 {
        if self.onnx.is_empty() {
            1
        } else {
            ONNX_FORMAT_VERSION
        }
    }

    /// The model of this kind, of either format (the safetensors entry first, should both be set).
    pub fn model(&self, kind: ModelKind) -> Option<ModelRef<'_>> {
        self.entry(kind)
            .map(ModelRef::Safetensors)
            .or_else(|| self.onnx.get(&kind).map(ModelRef::Onnx))
    }

    /// The safetensors entry of a model (see [`BundleMeta::model`] for either format).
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

#[cfg(test)]
mod tests {
    use super::*;

    fn onnx_entry() -> OnnxEntry {
        OnnxEntry {
            file: "sttr.onnx".into(),
            classes: Gesture::ALL[..11].to_vec(),
            temperature: 0.9,
            source: "export".into(),
            validation: None,
            test: None,
        }
    }

    #[test]
    fn onnx_entries_are_tagged_and_round_trip() {
        let mut meta = BundleMeta::new(Layout::Hands, 60);
        assert_eq!(meta.required_version(), 1);
        meta.onnx.insert(ModelKind::Sttr, onnx_entry());
        assert_eq!(meta.required_version(), ONNX_FORMAT_VERSION);
        let v = serde_json::to_value(&meta).unwrap();
        assert_eq!(v["sttr"]["format"], "onnx");
        assert_eq!(v["sttr"]["file"], "sttr.onnx");
        assert!(v.get("onnx").is_none(), "ONNX entries sit under the model's key");
        let back: BundleMeta = serde_json::from_value(v).unwrap();
        assert_eq!(back, meta);
        assert_eq!(
            back.model(ModelKind::Sttr).map(ModelRef::format),
            Some(ModelFormat::Onnx)
        );
        assert_eq!(back.model(ModelKind::Sttr).map(ModelRef::temperature), Some(0.9));
        assert!(back.entry(ModelKind::Sttr).is_none() && back.model(ModelKind::Mlp).is_none());
    }

    #[test]
    fn unknown_formats_and_incomplete_onnx_entries_are_refused() {
        let mut v = serde_json::to_value(BundleMeta::new(Layout::Hands, 60)).unwrap();
        v["mlp"] = serde_json::json!({"format": "tflite", "file": "mlp.tflite", "classes": []});
        let err = serde_json::from_value::<BundleMeta>(v.clone())
            .unwrap_err()
            .to_string();
        assert!(err.contains("unknown model format \"tflite\""), "{err}");
        v["mlp"] = serde_json::json!({"format": "onnx", "classes": []});
        let err = serde_json::from_value::<BundleMeta>(v).unwrap_err().to_string();
        assert!(err.contains("onnx model entry") && err.contains("file"), "{err}");
    }
}
