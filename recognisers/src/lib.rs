//! The recognisers: ST-TR over a window of frames, a per-frame MLP, and the paper's LSTM baseline.
//!
//! The streaming engine talks to them only through the two traits below, so that a candle model and
//! an ONNX Runtime model are interchangeable.

use diverlink_keypoints::Layout;

/// A classifier over a window of `window_len()` frames (row-major `window_len * layout.len()` values,
/// already normalised), writing one raw logit per class.
pub trait SequenceClassifier: Send {
    fn layout(&self) -> Layout;
    fn window_len(&self) -> usize;
    fn num_classes(&self) -> usize;
    /// Logits for one window. `out.len()` must equal `num_classes()`.
    fn logits_into(&mut self, window: &[f32], out: &mut [f32]) -> Result<(), RecogniserError>;
}

/// A classifier over a single normalised frame (`layout.len()` values).
pub trait FrameClassifier: Send {
    fn layout(&self) -> Layout;
    fn num_classes(&self) -> usize;
    fn logits_into(&mut self, frame: &[f32], out: &mut [f32]) -> Result<(), RecogniserError>;
}

/// Errors raised while running a recogniser.
#[derive(Debug, thiserror::Error)]
pub enum RecogniserError {
    #[error("input has {found} values, expected {expected} ({what})")]
    InputShape {
        expected: usize,
        found: usize,
        what: &'static str,
    },
    #[error("model computation failed: {0}")]
    Compute(String),
}

impl From<candle_core::Error> for RecogniserError {
    fn from(e: candle_core::Error) -> Self {
        RecogniserError::Compute(e.to_string())
    }
}

pub mod batch;
pub mod bench;
pub mod bundle;
pub mod config;
pub mod kernels;
pub mod lstm;
pub mod mlp;
mod nn;
#[cfg(feature = "onnx")]
pub mod onnx;
pub mod runtime;
pub mod sttr;
pub mod torch_import;
pub mod weights;

pub use bundle::{Bundle, BundleError, BundleMeta};
pub use config::{LstmConfig, MlpConfig, Pooling, SttrConfig, SttrPreset};
pub use nn::{TrainRng, seeded_init};

/// The three recognisers a bundle can hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ModelKind {
    /// The spatio-temporal transformer over a window.
    Sttr,
    /// The per-frame MLP.
    Mlp,
    /// The LSTM baseline over a window.
    Lstm,
}

impl ModelKind {
    pub const ALL: [ModelKind; 3] = [ModelKind::Sttr, ModelKind::Mlp, ModelKind::Lstm];

    pub fn name(self) -> &'static str {
        match self {
            ModelKind::Sttr => "sttr",
            ModelKind::Mlp => "mlp",
            ModelKind::Lstm => "lstm",
        }
    }
}

impl std::fmt::Display for ModelKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            ModelKind::Sttr => "ST-TR",
            ModelKind::Mlp => "MLP",
            ModelKind::Lstm => "LSTM",
        })
    }
}
