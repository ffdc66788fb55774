//! Evaluation on SDG11-layout data: metrics, clip and stream protocols, robustness sweeps, reports and plots.
//! `diverlink eval`.

pub mod clips;
pub mod metrics;
pub mod plots;
pub mod protocol;
pub mod report;
pub mod streams;
pub mod sweep;

/// Why an evaluation could not run.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error(transparent)]
    Engine(#[from] crate::engine::EngineError),
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    #[error(transparent)]
    Bundle(#[from] crate::recognisers::BundleError),
    #[error(transparent)]
    Train(#[from] crate::recognisers::train::TrainError),
    #[error(transparent)]
    Data(#[from] crate::sdg11::Sdg11Error),
    #[error(transparent)]
    Synth(#[from] crate::synth::SynthError),
    #[error(transparent)]
    Plot(#[from] plots::PlotError),
    #[error(transparent)]
    Report(#[from] report::ReportError),
    #[error("bundle {0} holds no model to evaluate")]
    NoModels(String),
    #[error(
        "clip {clip} is in the {found} layout; the bundle reads {expected} (hands can be cut from holistic, not the reverse)"
    )]
    Layout {
        clip: String,
        found: &'static str,
        expected: &'static str,
    },
    #[error("clip {0} has no frames")]
    EmptyClip(String),
    #[error("the LSTM failed: {0}")]
    Lstm(String),
    #[error("nothing to evaluate: {0}")]
    NoData(String),
    #[error("cannot use {path}: {source}")]
    Io {
        path: std::path::PathBuf,
        source: std::io::Error,
    },
}
