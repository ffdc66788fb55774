//! `diverlink.eval`: the `diverlink eval` standard protocol (`eval::protocol::run`), its report as a dict.

use std::path::PathBuf;

use diverlink::eval::protocol::{self, EvalOptions};
use pyo3::prelude::*;

use crate::{EvalError, message};

/// Evaluate on an SDG11-layout folder `data` (None: the built-in synthetic test set) and return
/// report.json as a dict; report.md, report.json and the figures are written into `out`. With `bundle`
/// (or without data) the bundle is evaluated on every clip; with data and no bundle, `runs` models are
/// trained and tested (the training protocol, minutes per run). `family_check`: also the bundle (or the
/// first run's) on synthetic families it was not trained on, the report's `family_check` (a few seconds).
#[pyfunction]
#[pyo3(signature = (data=None, bundle=None, config=None, out=PathBuf::from("eval-report"), runs=5, seed=0,
    epochs=40, mlp_epochs=15, sweep=false, lenient=false, family_check=true))]
#[allow(clippy::too_many_arguments)]
pub fn eval<'py>(
    py: Python<'py>,
    data: Option<PathBuf>,
    bundle: Option<PathBuf>,
    config: Option<PathBuf>,
    out: PathBuf,
    runs: usize,
    seed: u64,
    epochs: usize,
    mlp_epochs: usize,
    sweep: bool,
    lenient: bool,
    family_check: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let mut opts = EvalOptions::new(out);
    opts.data = data;
    opts.bundle = bundle;
    opts.config = config;
    opts.runs = runs;
    opts.seed = seed;
    opts.epochs = epochs;
    opts.mlp_epochs = mlp_epochs;
    opts.sweep = sweep;
    opts.lenient = lenient;
    opts.family_check = family_check;
    opts.command = "diverlink.eval (Python)".to_string();
    let json = py.detach(|| {
        let evaluation = protocol::run(&opts).map_err(|e| EvalError::new_err(message(&e)))?;
        serde_json::to_string(&evaluation.report).map_err(|e| EvalError::new_err(e.to_string()))
    })?;
    py.import("json")?.call_method1("loads", (json,))
}
