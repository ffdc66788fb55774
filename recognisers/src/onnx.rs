//! ONNX classifiers through ONNX Runtime (`ort`, loaded at run time from `ORT_DYLIB_PATH`, never
//! downloaded). An exported sequence model (input `(N, T, F)` float32, first output `(N, classes)` logits)
//! or per-frame model (input `(N, F)`) runs wherever a candle model does, through the same
//! [`SequenceClassifier`] / [`FrameClassifier`] traits.
//!
//! [`OnnxModel`] reads and checks a graph once: one float32 input of the expected shape (a dynamic batch,
//! or batch 1), a first output `(N, classes)`, and a probe run on zeros that yields `classes` finite
//! logits. Runnable instances are cheap to hand out; each owns its own session because ONNX Runtime
//! sessions must not run concurrently. The first instance takes the session the check opened, later
//! ones open theirs on first use.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use ort::environment::Environment;
use ort::session::Session;
use ort::session::builder::GraphOptimizationLevel;
use ort::value::{TensorElementType, TensorRef, ValueType};

use super::{FrameClassifier, RecogniserError, SequenceClassifier};
use diverlink_keypoints::Layout;

/// Why an ONNX model could not be opened or does not fit.
#[derive(Debug, thiserror::Error)]
pub enum OnnxError {
    #[error(
        "ORT_DYLIB_PATH is not set: point it at libonnxruntime.so (bash scripts/setup.sh, then \
         `source .venv/diverlink.env`)"
    )]
    NoLibrary,
    #[error("cannot load ONNX Runtime from {path}: {reason}")]
    Library { path: PathBuf, reason: String },
    #[error("cannot read ONNX model {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("cannot open ONNX model {path}: {reason}")]
    Model { path: PathBuf, reason: String },
    #[error("{path}: {reason}")]
    Signature { path: PathBuf, reason: String },
}

/// What an ONNX classifier reads per sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OnnxInput {
    /// `(N, window, features)`: a sequence model over a window of frames.
    Window { window: usize, features: usize },
    /// `(N, features)`: a per-frame model.
    Frame { features: usize },
}

impl OnnxInput {
    /// The input dimensions after the batch.
    fn dims(self) -> Vec<usize> {
        match self {
            OnnxInput::Window { window, features } => vec![window, features],
            OnnxInput::Frame { features } => vec![features],
        }
    }

    /// Values per sample.
    pub fn len(self) -> usize {
        // Checked on every call, so without building `dims`.
        match self {
            OnnxInput::Window { window, features } => window * features,
            OnnxInput::Frame { features } => features,
        }
    }

    pub fn is_empty(self) -> bool {
        self.len() == 0
    }

    fn describe(self) -> String {
        match self {
            OnnxInput::Window { window, features } => format!("(N, {window}, {features})"),
            OnnxInput::Frame { features } => format!("(N, {features})"),
        }
    }
}

/// The process-wide ONNX Runtime environment, loaded from `ORT_DYLIB_PATH` on first use (ONNX Runtime
/// allows one environment per process).
pub fn environment() -> Result<Environment, OnnxError> {
    static ENV: Mutex<Option<Environment>> = Mutex::new(None);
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

/// Whether a graph dimension (`-1` when dynamic) admits `want`. The batch (first) dimension must be
/// dynamic or 1, since the classifiers run one sample per call.
fn dims_fit(found: &[i64], want: &[usize]) -> bool {
    found.len() == want.len() + 1
        && (found[0] == -1 || found[0] == 1)
        && found[1..]
            .iter()
            .zip(want)
            .all(|(f, w)| *f == -1 || usize::try_from(*f).is_ok_and(|f| f == *w))
}

fn shape_text(found: &[i64]) -> String {
    let dims: Vec<String> = found
        .iter()
        .map(|d| if *d < 0 { "?".to_string() } else { d.to_string() })
        .collect();
    format!("({})", dims.join(", "))
}

struct Graph {
    path: PathBuf,
    bytes: Vec<u8>,
    layout: Layout,
    input: OnnxInput,
    classes: usize,
    threads: usize,
    env: Environment,
    /// The session the load-time check opened, for the first instance to take.
    spare: Mutex<Option<Session>>,
}

impl Graph {
    fn session(&self) -> Result<Session, OnnxError> {
        let model = |reason: String| OnnxError::Model {
            path: self.path.clone(),
            reason,
        };
        Session::builder(&self.env)
            .map_err(|e| model(e.to_string()))?
            .with_optimization_level(GraphOptimizationLevel::Level3)
            .map_err(|e| model(e.to_string()))?
            .with_intra_threads(self.threads.max(1))
            .map_err(|e| model(e.to_string()))?
            .commit_from_memory(&self.bytes)
            .map_err(|e| model(e.to_string()))
    }

    /// The graph's signature against what the bundle needs.
    fn check_signature(&self, session: &Session) -> Result<(), OnnxError> {
        let bad = |reason: String| OnnxError::Signature {
            path: self.path.clone(),
            reason,
        };
        let want = self.input.describe();
        let [input] = session.inputs() else {
            return Err(bad(format!(
                "the graph has {} inputs; a classifier takes one, {want} float32",
                session.inputs().len()
            )));
        };
        let ValueType::Tensor { ty, shape, .. } = input.dtype() else {
            return Err(bad(format!(
                "input {:?} is not a tensor; expected {want} float32",
                input.name()
            )));
        };
        if *ty != TensorElementType::Float32 {
            return Err(bad(format!(
                "input {:?} holds {ty:?}; expected float32",
                input.name()
            )));
        }
        if !dims_fit(shape, &self.input.dims()) {
            let needs = match self.input {
                OnnxInput::Window { window, .. } => {
                    format!("layout and {window}-frame window need")
                }
                OnnxInput::Frame { .. } => "layout needs".to_string(),
            };
            return Err(bad(format!(
                "input {:?} has shape {}; the bundle's {} {needs} {want}",
                input.name(),
                shape_text(shape),
                self.layout.name(),
            )));
        }
        let Some(output) = session.outputs().first() else {
            return Err(bad("the graph has no output".into()));
        };
        let ValueType::Tensor { ty, shape, .. } = output.dtype() else {
            return Err(bad(format!("output {:?} is not a tensor", output.name())));
        };
        if *ty != TensorElementType::Float32 {
            return Err(bad(format!(
                "output {:?} holds {ty:?}; expected float32 logits",
                output.name()
            )));
        }
        if !dims_fit(shape, &[self.classes]) {
            return Err(bad(format!(
                "output {:?} has shape {}; the bundle lists {} classes, so it needs (N, {})",
                output.name(),
                shape_text(shape),
                self.classes,
                self.classes
            )));
        }
        Ok(())
    }

    /// Logits of one sample into `out`.
    fn run(&self, session: &mut Session, input: &[f32], out: &mut [f32]) -> Result<(), RecogniserError> {
        let compute =
            |e: ort::Error| RecogniserError::Compute(format!("ONNX Runtime on {}: {e}", self.path.display()));
        let mut shape = vec![1usize];
        shape.extend(self.input.dims());
        let tensor = TensorRef::from_array_view((shape, input)).map_err(compute)?;
        let outputs = session.run(ort::inputs![tensor]).map_err(compute)?;
        let (_, logits) = outputs[0].try_extract_tensor::<f32>().map_err(compute)?;
        if logits.len() != out.len() {
            return Err(RecogniserError::Compute(format!(
                "{}: the ONNX model gave {} logits, expected {}",
                self.path.display(),
                logits.len(),
                out.len()
            )));
        }
        out.copy_from_slice(logits);
        Ok(())
    }
}

/// A checked ONNX classifier graph; clones share it. Instances come from [`OnnxModel::sequence`] or
/// [`OnnxModel::frame`].
#[derive(Clone)]
pub struct OnnxModel {
    graph: Arc<Graph>,
}

impl std::fmt::Debug for OnnxModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnnxModel")
            .field("path", &self.graph.path)
            .field("input", &self.graph.input)
            .field("classes", &self.graph.classes)
            .finish()
    }
}

impl OnnxModel {
    /// Read `path` and check it (see the module docs).
    pub fn open(
        path: &Path,
        layout: Layout,
        input: OnnxInput,
        classes: usize,
        threads: usize,
    ) -> Result<OnnxModel, OnnxError> {
        let bytes = std::fs::read(path).map_err(|source| OnnxError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_bytes(path, bytes, layout, input, classes, threads)
    }

    /// As [`OnnxModel::open`] for a graph already read from `path` (named in errors).
    pub fn from_bytes(
        path: &Path,
        bytes: Vec<u8>,
        layout: Layout,
        input: OnnxInput,
        classes: usize,
        threads: usize,
    ) -> Result<OnnxModel, OnnxError> {
        let features = match input {
            OnnxInput::Window { features, .. } | OnnxInput::Frame { features } => features,
        };
        if features != layout.len() {
            return Err(OnnxError::Signature {
                path: path.to_path_buf(),
                reason: format!(
                    "asked for {features} features per frame in the {} layout ({} values)",
                    layout.name(),
                    layout.len()
                ),
            });
        }
        let graph = Graph {
            path: path.to_path_buf(),
            bytes,
            layout,
            input,
            classes,
            threads,
            env: environment()?,
            spare: Mutex::new(None),
        };
        let mut session = graph.session()?;
        graph.check_signature(&session)?;
        // Shapes can be dynamic; a run on zeros proves the graph computes `classes` finite logits.
        let mut probe = vec![0f32; classes];
        graph
            .run(&mut session, &vec![0f32; input.len()], &mut probe)
            .map_err(|e| OnnxError::Signature {
                path: path.to_path_buf(),
                reason: format!("a probe run on {} zeros failed: {e}", input.describe()),
            })?;
        if let Some(bad) = probe.iter().find(|v| !v.is_finite()) {
            return Err(OnnxError::Signature {
                path: path.to_path_buf(),
                reason: format!("a probe run on zeros gave a non-finite logit ({bad})"),
            });
        }
        *graph.spare.lock().unwrap_or_else(|e| e.into_inner()) = Some(session);
        Ok(OnnxModel {
            graph: Arc::new(graph),
        })
    }

    pub fn path(&self) -> &Path {
        &self.graph.path
    }

    pub fn input(&self) -> OnnxInput {
        self.graph.input
    }

    pub fn num_classes(&self) -> usize {
        self.graph.classes
    }

    fn instance(&self) -> Instance {
        let session = self.graph.spare.lock().unwrap_or_else(|e| e.into_inner()).take();
        Instance {
            graph: self.graph.clone(),
            session,
        }
    }

    /// A runnable sequence classifier, or `None` for a per-frame graph.
    pub fn sequence(&self) -> Option<OnnxSequence> {
        match self.graph.input {
            OnnxInput::Window { window, .. } => Some(OnnxSequence {
                inner: self.instance(),
                window,
            }),
            OnnxInput::Frame { .. } => None,
        }
    }

    /// A runnable frame classifier, or `None` for a sequence graph.
    pub fn frame(&self) -> Option<OnnxFrame> {
        match self.graph.input {
            OnnxInput::Frame { .. } => Some(OnnxFrame {
                inner: self.instance(),
            }),
            OnnxInput::Window { .. } => None,
        }
    }
}

/// One runnable copy: the shared graph and this copy's own session (opened on first use).
struct Instance {
    graph: Arc<Graph>,
    session: Option<Session>,
}

impl Instance {
    fn logits_into(
        &mut self,
        input: &[f32],
        out: &mut [f32],
        what: &'static str,
    ) -> Result<(), RecogniserError> {
        let g = &self.graph;
        if input.len() != g.input.len() {
            return Err(RecogniserError::InputShape {
                expected: g.input.len(),
                found: input.len(),
                what,
            });
        }
        if out.len() != g.classes {
            return Err(RecogniserError::InputShape {
                expected: g.classes,
                found: out.len(),
                what: "ONNX logits",
            });
        }
        let session = match &mut self.session {
            Some(s) => s,
            slot => slot.insert(g.session().map_err(|e| RecogniserError::Compute(e.to_string()))?),
        };
        g.run(session, input, out)
    }
}

/// A sequence classifier running an ONNX graph, batch 1.
pub struct OnnxSequence {
    inner: Instance,
    window: usize,
}

impl OnnxSequence {
    /// Open and check `path` for windows of `window` frames in `layout`, `classes` logits out, on
    /// `threads` intra-op threads.
    pub fn open(
        path: &Path,
        layout: Layout,
        window: usize,
        classes: usize,
        threads: usize,
    ) -> Result<Self, OnnxError> {
        let input = OnnxInput::Window {
            window,
            features: layout.len(),
        };
        let model = OnnxModel::open(path, layout, input, classes, threads)?;
        Ok(model.sequence().expect("a window input"))
    }
}

impl SequenceClassifier for OnnxSequence {
    fn layout(&self) -> Layout {
        self.inner.graph.layout
    }
    fn window_len(&self) -> usize {
        self.window
    }
    fn num_classes(&self) -> usize {
        self.inner.graph.classes
    }
    fn logits_into(&mut self, window: &[f32], out: &mut [f32]) -> Result<(), RecogniserError> {
        self.inner
            .logits_into(window, out, "ONNX window (frames x features)")
    }
}

/// A frame classifier running an ONNX graph, batch 1.
pub struct OnnxFrame {
    inner: Instance,
}

impl OnnxFrame {
    /// Open and check `path` for single frames in `layout`, `classes` logits out.
    pub fn open(path: &Path, layout: Layout, classes: usize, threads: usize) -> Result<Self, OnnxError> {
        let input = OnnxInput::Frame {
            features: layout.len(),
        };
        let model = OnnxModel::open(path, layout, input, classes, threads)?;
        Ok(model.frame().expect("a frame input"))
    }
}

impl FrameClassifier for OnnxFrame {
    fn layout(&self) -> Layout {
        self.inner.graph.layout
    }
    fn num_classes(&self) -> usize {
        self.inner.graph.classes
    }
    fn logits_into(&mut self, frame: &[f32], out: &mut [f32]) -> Result<(), RecogniserError> {
        self.inner.logits_into(frame, out, "ONNX frame (features)")
    }
}

/// The width of the first output of the graph at `path` when it is static (`(N, C)` with C known), for
/// importers that take the class count from the model.
pub fn output_width(path: &Path) -> Result<Option<usize>, OnnxError> {
    let env = environment()?;
    let model = |reason: String| OnnxError::Model {
        path: path.to_path_buf(),
        reason,
    };
    let bytes = std::fs::read(path).map_err(|source| OnnxError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let session = Session::builder(&env)
        .map_err(|e| model(e.to_string()))?
        .commit_from_memory(&bytes)
        .map_err(|e| model(e.to_string()))?;
    Ok(session
        .outputs()
        .first()
        .and_then(|o| o.dtype().tensor_shape())
        .and_then(|s| match &s[..] {
            [_, c] => usize::try_from(*c).ok(),
            _ => None,
        }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dims_fit_takes_a_dynamic_or_unit_batch_and_exact_or_dynamic_rest() {
        assert!(dims_fit(&[-1, 60, 225], &[60, 225]));
        assert!(dims_fit(&[1, 60, 225], &[60, 225]));
        assert!(dims_fit(&[-1, -1, 225], &[60, 225]));
        assert!(!dims_fit(&[4, 60, 225], &[60, 225]));
        assert!(!dims_fit(&[-1, 60, 126], &[60, 225]));
        assert!(!dims_fit(&[-1, 225], &[60, 225]));
        assert!(dims_fit(&[-1, 12], &[12]));
        assert!(!dims_fit(&[-1, 11], &[12]));
        assert_eq!(shape_text(&[-1, 60, 126]), "(?, 60, 126)");
    }
}
