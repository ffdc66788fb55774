//! `diverlink._native`: the DiverLink engine from Python (pyo3). The package `diverlink`
//! (python/diverlink/) re-exports it and carries the typed stubs; docs/bindings.md is the user's guide.
//!
//! Every Rust error becomes an exception whose message is the Rust error's message (its `Display`), of
//! a class that says which stage failed. The models run with the GIL released.

mod decision;
mod engine;
mod eval;
mod frame;
mod session;

use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;

create_exception!(
    diverlink,
    DiverlinkError,
    PyException,
    "Base class of every DiverLink error."
);
create_exception!(
    diverlink,
    BundleError,
    DiverlinkError,
    "A model bundle could not be loaded."
);
create_exception!(
    diverlink,
    ConfigError,
    DiverlinkError,
    "An engine config is invalid or unreadable."
);
create_exception!(
    diverlink,
    FrameError,
    DiverlinkError,
    "A frame is not a keypoint vector (shape, dtype, NaN)."
);
create_exception!(
    diverlink,
    EngineError,
    DiverlinkError,
    "The engine failed while running its models."
);
create_exception!(diverlink, EvalError, DiverlinkError, "An evaluation failed.");
create_exception!(
    diverlink,
    SessionError,
    DiverlinkError,
    "The control session failed: the vehicle link, the engine or the mission."
);

/// The error's message, as the Rust library prints it.
pub(crate) fn message(e: &dyn std::error::Error) -> String {
    e.to_string()
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("DiverlinkError", py.get_type::<DiverlinkError>())?;
    m.add("BundleError", py.get_type::<BundleError>())?;
    m.add("ConfigError", py.get_type::<ConfigError>())?;
    m.add("FrameError", py.get_type::<FrameError>())?;
    m.add("EngineError", py.get_type::<EngineError>())?;
    m.add("EvalError", py.get_type::<EvalError>())?;
    m.add("SessionError", py.get_type::<SessionError>())?;
    m.add_class::<engine::Engine>()?;
    m.add_class::<decision::Decision>()?;
    m.add_class::<session::Session>()?;
    m.add_function(wrap_pyfunction!(eval::eval, m)?)?;
    m.add_function(wrap_pyfunction!(engine::default_bundle_dir, m)?)?;
    m.add("GESTURES", diverlink::Gesture::ALL.map(|g| g.name()).to_vec())?;
    Ok(())
}
