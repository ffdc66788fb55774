//! ONNX classifiers through ONNX Runtime (`ort`, loaded at run time from `ORT_DYLIB_PATH`, never
//! downloaded). An exported ST-TR (input `(N, T, F)` float32, output `(N, classes)` logits) runs
//! wherever a candle model does, through the same [`SequenceClassifier`] trait.

use std::path::{Path, PathBuf};

use ort::environment::Environment;
use ort::session::Session;
use ort::session::builder::GraphOptimizationLevel;
use ort::value::TensorRef;

use super::{RecogniserError, SequenceClassifier};
use crate::keypoints::Layout;

/// Why an ONNX model could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum OnnxError {
    #[error(
        "ORT_DYLIB_PATH is not set: point it at libonnxruntime.so (bash scripts/setup.sh, then \
         `source .venv/diverlink.env`)"
    )]
    NoLibrary,
    #[error("cannot load ONNX Runtime from {path}: {reason}")]
    Library { path: PathBuf, reason: String },
    #[error("cannot open ONNX model {path}: {reason}")]
    Model { path: PathBuf, reason: String },
}

/// The process-wide ONNX Runtime environment, loaded from `ORT_DYLIB_PATH` on first use (ONNX Runtime
/// allows one environment per process).
pub fn environment() -> Result<Environment, OnnxError> {
    static ENV: std::sync::Mutex<Option<Environment>> = std::sync::Mutex::new(None);
    let mut slot = ENV.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(env) = slot.as_ref() {
        return Ok(env.clone());
    }
    let path = PathBuf::from(std::env::var_os("ORT_DYLIB_PATH").ok_or(OnnxError::NoLibrary)?);
    let lib = |reason: String| OnnxError::Library {
        path: path.clone(),
        reason,
    };
    let env = ort::init_from(&path)
        .map_err(|e| lib(e.to_string()))?
        .build()
        .map_err(|e| lib(e.to_string()))?;
    *slot = Some(env.clone());
    Ok(env)
}

/// A sequence classifier running an ONNX graph on one intra-op thread (batch 1).
pub struct OnnxSequence {
    session: Session,
    layout: Layout,
    window: usize,
    classes: usize,
    _env: Environment,
}

impl OnnxSequence {
    /// Open `path` for windows of `window` frames in `layout`, `classes` logits out, on `threads` threads.
    pub fn open(
        path: &Path,
        layout: Layout,
        window: usize,
        classes: usize,
        threads: usize,
    ) -> Result<Self, OnnxError> {
        let env = environment()?;
        let model = |reason: String| OnnxError::Model {
            path: path.to_path_buf(),
            reason,
        };
        let session = Session::builder(&env)
            .map_err(|e| model(e.to_string()))?
            .with_optimization_level(GraphOptimizationLevel::Level3)
            .map_err(|e| model(e.to_string()))?
            .with_intra_threads(threads.max(1))
            .map_err(|e| model(e.to_string()))?
            .commit_from_file(path)
            .map_err(|e| model(e.to_string()))?;
        Ok(OnnxSequence {
            session,
            layout,
            window,
            classes,
            _env: env,
        })
    }
}

impl SequenceClassifier for OnnxSequence {
    fn layout(&self) -> Layout {
        self.layout
    }
    fn window_len(&self) -> usize {
        self.window
    }
    fn num_classes(&self) -> usize {
        self.classes
    }
    fn logits_into(&mut self, window: &[f32], out: &mut [f32]) -> Result<(), RecogniserError> {
        let f = self.layout.len();
        if window.len() != self.window * f {
            return Err(RecogniserError::InputShape {
                expected: self.window * f,
                found: window.len(),
                what: "ONNX window (frames x features)",
            });
        }
        if out.len() != self.classes {
            return Err(RecogniserError::InputShape {
                expected: self.classes,
                found: out.len(),
                what: "ONNX logits",
            });
        }
        let compute = |e: ort::Error| RecogniserError::Compute(format!("ONNX Runtime: {e}"));
        let input = TensorRef::from_array_view(([1usize, self.window, f], window)).map_err(compute)?;
        let outputs = self.session.run(ort::inputs![input]).map_err(compute)?;
        let (_, logits) = outputs[0].try_extract_tensor::<f32>().map_err(compute)?;
        if logits.len() != self.classes {
            return Err(RecogniserError::Compute(format!(
                "the ONNX model gave {} logits, expected {}",
                logits.len(),
                self.classes
            )));
        }
        out.copy_from_slice(logits);
        Ok(())
    }
}
