//! The gesture vocabulary (re-exported from `diverlink-fsm`, where the mission needs it without any ML).

pub use diverlink_fsm::gesture::{Gesture, Kind, UnknownGesture};
