//! One ONNX model on ONNX Runtime, and the folder of converted MediaPipe models.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ort::session::Session;
use ort::session::builder::GraphOptimizationLevel;
use ort::value::TensorRef;

use super::VisionError;

/// The folder `scripts/setup-vision.sh` writes the converted models into.
pub fn default_model_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os("DIVERLINK_MEDIAPIPE_DIR") {
        return PathBuf::from(dir);
    }
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("models")
        .join("mediapipe")
}

static ENV: OnceLock<Result<ort::environment::Environment, String>> = OnceLock::new();

/// The process-wide ONNX Runtime environment, loaded from `ORT_DYLIB_PATH` (never downloaded).
fn environment() -> Result<&'static ort::environment::Environment, VisionError> {
    let env = ENV.get_or_init(|| {
        let path = std::env::var_os("ORT_DYLIB_PATH").ok_or_else(|| {
            "ORT_DYLIB_PATH is not set; run scripts/setup.sh and `source .venv/diverlink.env`".to_string()
        })?;
        let builder = ort::init_from(&path).map_err(|e| {
            format!(
                "cannot load ONNX Runtime from {}: {e}",
                Path::new(&path).display()
            )
        })?;
        builder
            .with_name("diverlink-vision")
            .build()
            .map_err(|e| e.to_string())
    });
    env.as_ref().map_err(|e| VisionError::Runtime(e.clone()))
}

/// A loaded model with one NHWC float input.
pub struct OrtModel {
    session: Session,
    name: String,
    input_shape: [usize; 4],
}

impl OrtModel {
    /// Load `<dir>/<name>.onnx` with `threads` intra-op threads.
    pub fn load(
        dir: &Path,
        name: &str,
        input_shape: [usize; 4],
        threads: usize,
    ) -> Result<OrtModel, VisionError> {
        let path = dir.join(format!("{name}.onnx"));
        if !path.is_file() {
            return Err(VisionError::MissingModel { path });
        }
        let env = environment()?;
        let err = |e: ort::Error| VisionError::Model {
            path: path.clone(),
            reason: e.to_string(),
        };
        let session = Session::builder(env)
            .map_err(err)?
            .with_optimization_level(GraphOptimizationLevel::Level3)
            .map_err(|e| err(e.into()))?
            .with_intra_threads(threads.max(1))
            .map_err(|e| err(e.into()))?
            .with_inter_threads(1)
            .map_err(|e| err(e.into()))?
            // Idle intra-op threads that spin would take the core the other hand's model runs on.
            .with_intra_op_spinning(false)
            .map_err(|e| err(e.into()))?
            .commit_from_file(&path)
            .map_err(err)?;
        Ok(OrtModel {
            session,
            name: name.to_string(),
            input_shape,
        })
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// Run on one input; returns every output flattened, in the model's output order.
    pub fn run(&mut self, input: &[f32]) -> Result<Vec<Vec<f32>>, VisionError> {
        let expected: usize = self.input_shape.iter().product();
        if input.len() != expected {
            return Err(VisionError::Runtime(format!(
                "{}: input has {} values, expected {expected}",
                self.name,
                input.len()
            )));
        }
        let err = |e: ort::Error| VisionError::Runtime(format!("{}: {e}", self.name));
        let tensor = TensorRef::from_array_view((self.input_shape, input)).map_err(err)?;
        let outputs = self.session.run(ort::inputs![tensor]).map_err(err)?;
        let mut out = Vec::with_capacity(outputs.len());
        for (_, value) in outputs.iter() {
            let (_, data) = value.try_extract_tensor::<f32>().map_err(err)?;
            out.push(data.to_vec());
        }
        Ok(out)
    }
}
