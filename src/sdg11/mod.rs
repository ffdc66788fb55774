//! The SDG11 data set in its authors' folder layout: clips of keypoint frames, continuous recordings with
//! ground-truth segments, splits and augmentation.
//!
//! ```text
//! <root>/<CLASS>/<sequence>/<frame>.npy   one vector (225 or 126) per frame, frames numbered from 0
//! <root>/<CLASS>/<sequence>.npy           or one (T, F) array per clip
//! <root>/streams/<name>.npy + <name>.csv  continuous recordings (N, F) with start_frame,end_frame,label
//! <root>/manifest.csv                     optional: clip -> diver / recording day, for grouped splits
//! ```

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::gesture::Gesture;
use crate::keypoints::{Frame, Layout};

/// One labelled gesture clip.
#[derive(Debug, Clone, PartialEq)]
pub struct Clip {
    pub label: Gesture,
    /// Frames after length handling (normally 60).
    pub frames: Vec<Frame>,
    /// Path relative to the data root (`ASCEND/12` or `ASCEND/12.npy`).
    pub path: String,
    /// Group for grouped splits (diver or recording day), from the manifest.
    pub group: Option<String>,
}

/// A ground-truth segment of a continuous recording: frames `start..end` show `label`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Segment {
    pub start: usize,
    pub end: usize,
    pub label: Gesture,
}

/// A continuous recording from `streams/`.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    pub name: String,
    pub frames: Vec<Frame>,
    /// Frame rate (frames per second) the recording was made at.
    pub fps: f64,
    pub segments: Vec<Segment>,
}

/// A clip or file that was not loaded (lenient mode) and why.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Rejected {
    pub path: String,
    pub reason: String,
}

/// What loading found besides the data itself.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LoadReport {
    /// Missing frame files inside clips that were filled (carried forward).
    pub filled_gaps: usize,
    /// Clips resampled, padded or cropped to the target length.
    pub resized_clips: usize,
    pub rejected: Vec<Rejected>,
    /// Warnings such as skipped unknown folders.
    pub warnings: Vec<String>,
}

/// A loaded data root.
#[derive(Debug, Clone)]
pub struct Dataset {
    pub root: PathBuf,
    pub layout: Layout,
    pub clips: Vec<Clip>,
    pub recordings: Vec<Recording>,
    pub report: LoadReport,
}
