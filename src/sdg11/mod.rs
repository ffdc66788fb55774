//! The SDG11 data set in its authors' folder layout: clips of keypoint frames, continuous recordings with
//! ground-truth segments, splits and augmentation.
//!
//! ```text
//! <root>/<CLASS>/<sequence>/<frame>.npy   one vector (225 or 126) per frame, frames numbered from 0
//! <root>/<CLASS>/<sequence>.npy           or one (T, F) array per clip
//! <root>/streams/<name>.npy + <name>.csv  continuous recordings (N, F) with start_frame,end_frame,label
//! <root>/manifest.csv                     optional: clip -> diver / recording day, for grouped splits
//! ```
//!
//! [`load()`] reads a tree (in parallel) with the [`LoadOptions`]; every defect is an [`Sdg11Error`]
//! naming the file relative to the root. [`npy`] reads single files, [`write`](mod@write) writes the
//! same layout, [`split`] and [`augment`] implement the paper's protocol, [`partition`] separates training, validation
//! and held-out clips for `train` (by diver where the manifest says whose each clip is), and [`summary`] is what
//! `diverlink inspect` prints.
//! The layout, options and errors are documented in `docs/data.md`.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::gesture::Gesture;
use crate::keypoints::{Frame, Layout};

pub mod augment;
mod clip;
mod error;
pub mod length;
mod load;
mod manifest;
pub mod npy;
pub mod partition;
mod replay;
pub mod split;
mod stream;
pub mod summary;
pub mod write;

pub use error::Sdg11Error;
pub use length::LengthPolicy;
pub use load::{ClipInfo, Loaded, load, load_detailed};
pub use replay::Keypoints;
pub use stream::read_recording;
pub use write::{write_array_npy, write_frame, write_frame_npy, write_values_npy};

/// The length every clip is brought to by default: 60 frames, 2 s at 30 FPS, as in the paper.
pub const CLIP_LEN: usize = 60;
/// Frame rate of the recordings in `streams/` (the authors' camera rate).
pub const STREAM_FPS: f64 = 30.0;

/// How [`load()`] reads a tree.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LoadOptions {
    /// Frames per clip after length handling (60; 0 keeps every clip's length, as `LengthPolicy::Keep`).
    pub target_len: usize,
    /// What to do with clips of another length.
    pub length_policy: LengthPolicy,
    /// Skip defective clips (listed in [`LoadReport::rejected`]) instead of failing.
    pub lenient: bool,
    /// Skip folders that are not a class name (with a warning) instead of failing.
    pub skip_unknown_classes: bool,
    /// Insist on one layout; `None` takes the layout of the majority of clips.
    pub layout: Option<Layout>,
}

impl Default for LoadOptions {
    fn default() -> Self {
        LoadOptions {
            target_len: CLIP_LEN,
            length_policy: LengthPolicy::Resample,
            lenient: false,
            skip_unknown_classes: false,
            layout: None,
        }
    }
}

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

impl Recording {
    /// The frame rate to time the frames by: `fps`, or [`STREAM_FPS`] when it is not a positive number.
    pub fn frame_rate(&self) -> f64 {
        if self.fps.is_finite() && self.fps > 0.0 {
            self.fps
        } else {
            STREAM_FPS
        }
    }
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
