//! DiverLink: diver hand-signal recognition for a BlueROV2.
//!
//! Data flows one way: keypoint frames -> window -> recognisers (ST-TR, per-frame MLP) -> arbiter ->
//! decisions -> mission (`diverlink-fsm`) -> commands -> ArduSub link. See `docs/architecture.md`.

pub mod arbiter;
pub mod ardusub;
pub mod config;
pub mod decision_file;
pub mod engine;
pub mod eval;
pub mod gesture;
pub mod progress;
pub mod sdg11;
pub mod session;
pub mod synth;
pub mod train;
#[cfg(feature = "video")]
pub mod vision;

pub use diverlink_fsm as fsm;
/// Keypoint frames, layouts and normalisation (the `diverlink-keypoints` crate).
pub use diverlink_keypoints as keypoints;
/// The recognisers, their runtime, kernels and bundles (the `diverlink-recognisers` crate).
pub use diverlink_recognisers as recognisers;
pub use gesture::{Gesture, Kind};
pub use keypoints::{Frame, Layout};

/// `models/default` in this repository: the shipped bundle (weights, metadata, calibration and its
/// tuned `engine.toml`), used wherever no bundle is named.
pub fn default_bundle_dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("models")
        .join("default")
}
