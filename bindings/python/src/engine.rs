//! `diverlink.Engine`: the streaming engine over a bundle and an engine config.

use std::path::PathBuf;
use std::sync::{Mutex, MutexGuard};

use diverlink::config::Config;
use diverlink::engine;
use diverlink::recognisers::Bundle;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::decision::Decision;
use crate::frame::{read_values, to_frame};
use crate::{BundleError, ConfigError, EngineError, FrameError, message};

/// The committed default bundle's directory (in the source tree this module was built from).
#[pyfunction]
pub fn default_bundle_dir() -> PathBuf {
    diverlink::default_bundle_dir()
}

/// The streaming engine: frames in, a decision every `window.stride` frames.
///
/// The lock makes the engine shareable between Python threads (the models run without the GIL, so a
/// second thread's call waits for the first's step instead of interleaving with it).
#[pyclass(module = "diverlink")]
pub struct Engine {
    inner: Mutex<engine::Engine>,
}

impl Engine {
    fn lock(&self) -> MutexGuard<'_, engine::Engine> {
        // A panic inside a step cannot leave the engine half-updated in a way that matters more than
        // the panic itself, which already surfaced as an exception.
        self.inner.lock().unwrap_or_else(|p| p.into_inner())
    }
}

#[pymethods]
impl Engine {
    /// Load `bundle` (default: the committed default bundle) and `config` (default: the bundle's
    /// engine.toml, else the built-in default).
    #[new]
    #[pyo3(signature = (bundle=None, config=None))]
    fn new(py: Python<'_>, bundle: Option<PathBuf>, config: Option<PathBuf>) -> PyResult<Engine> {
        let dir = bundle.unwrap_or_else(diverlink::default_bundle_dir);
        py.detach(|| {
            let bundle = Bundle::load(&dir).map_err(|e| BundleError::new_err(message(&e)))?;
            let config = match &config {
                Some(p) => Config::from_file(p),
                None => Config::for_bundle(&bundle),
            }
            .map_err(|e| ConfigError::new_err(message(&e)))?;
            let inner = engine::Engine::new(&bundle, config).map_err(engine_err)?;
            Ok(Engine {
                inner: Mutex::new(inner),
            })
        })
    }

    /// Feed one frame taken at `t` seconds: a 1-D float32/float64 array of 225 (holistic) or 126
    /// (hands) values; `presence` (pose, left hand, right hand) marks parts missing whatever their values.
    /// Returns the decision on a decision step, else None.
    #[pyo3(signature = (frame, t, presence=None))]
    fn push(
        &self,
        py: Python<'_>,
        frame: &Bound<'_, PyAny>,
        t: f64,
        presence: Option<[bool; 3]>,
    ) -> PyResult<Option<Decision>> {
        let mut values = Vec::with_capacity(diverlink::keypoints::HOLISTIC_LEN);
        read_values(frame, &mut values)?;
        py.detach(|| {
            let frame = to_frame(&mut values, presence).map_err(FrameError::new_err)?;
            self.lock()
                .push(&frame, t)
                .map(|d| d.as_ref().map(Decision::from))
                .map_err(engine_err)
        })
    }

    /// Stall detection without a frame: a stalled decision while no frame has come for
    /// `stream.stall_after_s`, else None.
    fn tick(&self, t: f64) -> Option<Decision> {
        self.lock().tick(t).as_ref().map(Decision::from)
    }

    /// Forget the stream (window, MLP history, active gesture, clock); stats and config stay.
    fn reset(&self) {
        self.lock().reset_stream();
    }

    /// Replace the engine config from a TOML file; an invalid one raises ConfigError and the old one stays.
    fn set_config(&self, path: PathBuf) -> PyResult<()> {
        let c = Config::from_file(&path).map_err(|e| ConfigError::new_err(message(&e)))?;
        self.lock()
            .set_config(c)
            .map_err(|e| ConfigError::new_err(message(&e)))
    }

    /// The layout the models read: "holistic" or "hands".
    #[getter]
    fn layout(&self) -> &'static str {
        self.lock().layout().name()
    }

    /// The engine config in use, as TOML text.
    #[getter]
    fn config_toml(&self) -> String {
        self.lock().config().to_toml_string()
    }

    /// What happened to the frames pushed so far (counters, as `engine::EngineStats`).
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.lock().stats();
        let d = PyDict::new(py);
        for (k, v) in [
            ("frames_in", s.frames_in),
            ("frames_accepted", s.frames_accepted),
            ("empty_frames", s.empty_frames),
            ("non_finite_parts", s.non_finite_parts),
            ("out_of_order", s.out_of_order),
            ("bad_timestamps", s.bad_timestamps),
            ("gap_resets", s.gap_resets),
            ("stalls", s.stalls),
            ("sttr_runs", s.sttr_runs),
            ("mlp_runs", s.mlp_runs),
            ("decisions", s.decisions),
            ("fired", s.fired),
            ("config_reloads", s.config_reloads),
        ] {
            d.set_item(k, v)?;
        }
        Ok(d)
    }
}

fn engine_err(e: engine::EngineError) -> PyErr {
    match e {
        engine::EngineError::Config(c) => ConfigError::new_err(message(&c)),
        e => EngineError::new_err(message(&e)),
    }
}
