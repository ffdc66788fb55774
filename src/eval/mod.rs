//! Evaluation on SDG11-layout data: metrics, clip and stream protocols, the transfer protocol on held-out
//! synthetic families, robustness sweeps, reports and plots.
//! `diverlink eval`.

pub mod clips;
pub mod metrics;
pub mod plots;
pub mod protocol;
pub mod report;
pub mod streams;
pub mod sweep;
pub mod transfer;
pub mod tune;

/// Why an evaluation could not run.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error(transparent)]
    Engine(Box<crate::engine::EngineError>),
    #[error(transparent)]
    Config(Box<crate::config::ConfigError>),
    #[error(transparent)]
    Bundle(Box<crate::recognisers::BundleError>),
    #[error(transparent)]
    Train(Box<crate::train::TrainError>),
    #[error(transparent)]
    Data(Box<crate::sdg11::Sdg11Error>),
    #[error(transparent)]
    Synth(Box<crate::synth::SynthError>),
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

// The wrapped errors are large (paths, sources); boxing keeps every `Result<_, EvalError>` small.
macro_rules! boxed_from {
    ($($variant:ident: $ty:ty),* $(,)?) => {$(
        impl From<$ty> for EvalError {
            fn from(e: $ty) -> Self {
                EvalError::$variant(Box::new(e))
            }
        }
    )*};
}

boxed_from!(
    Engine: crate::engine::EngineError,
    Config: crate::config::ConfigError,
    Bundle: crate::recognisers::BundleError,
    Train: crate::train::TrainError,
    Data: crate::sdg11::Sdg11Error,
    Synth: crate::synth::SynthError,
);
