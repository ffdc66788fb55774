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
pub mod keypoints;
pub mod recognisers;
pub mod sdg11;
pub mod session;
pub mod synth;
#[cfg(feature = "video")]
pub mod vision;

pub use diverlink_fsm as fsm;
pub use gesture::{Gesture, Kind};
pub use keypoints::{Frame, Layout};
