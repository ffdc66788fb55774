//! Everything that can be wrong with an SDG11-layout tree, each naming the file (relative to the data
//! root) and what was expected.

use crate::gesture::Gesture;
use crate::keypoints::FrameError;

/// A defect found while reading an SDG11-layout tree. `path` is always relative to the data root, so
/// that the message reads the same on every machine.
#[derive(Debug, thiserror::Error)]
pub enum Sdg11Error {
    #[error("{path}: cannot read")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: empty file (0 bytes); expected a .npy array")]
    EmptyFile { path: String },
    #[error("{path}: not a .npy file ({reason}); expected an array written by numpy.save")]
    NotNpy { path: String, reason: String },
    #[error("{path}: truncated: {what} needs {expected} bytes but the file holds only {found}")]
    Truncated {
        path: String,
        what: &'static str,
        expected: u64,
        found: u64,
    },
    #[error(
        "{path}: the header declares shape {shape:?} of {dtype} ({expected} data bytes) but the file \
         holds {found} data bytes: the header lies about the data size"
    )]
    SizeMismatch {
        path: String,
        shape: Vec<u64>,
        dtype: String,
        expected: u64,
        found: u64,
    },
    #[error("{path}: unreadable .npy header: {reason}")]
    BadHeader { path: String, reason: String },
    #[error("{path}: dtype {found} is not supported; expected float64 ('<f8'/'>f8') or float32")]
    Dtype { path: String, found: String },
    #[error("{path}: shape {found:?}; expected {expected}")]
    Shape {
        path: String,
        found: Vec<u64>,
        expected: String,
    },
    #[error("{path}{}: {source}", row.map(|r| format!(" row {r}")).unwrap_or_default())]
    Frame {
        path: String,
        /// Row of a (T, F) array; `None` for a per-frame file.
        row: Option<usize>,
        #[source]
        source: FrameError,
    },
    #[error(
        "{path}: {found} values per frame, but this tree holds {expected} ({layout} layout, {because}); \
         one tree must not mix feature sizes"
    )]
    MixedFeatureSize {
        path: String,
        expected: usize,
        found: usize,
        layout: &'static str,
        because: String,
    },
    #[error("{path}: unknown class folder {name:?}; known names: {known}", known = Gesture::known_names())]
    UnknownClass { path: String, name: String },
    #[error("{path}: class folder holds no clips; expected numbered sequence folders or <seq>.npy files")]
    EmptyClass { path: String },
    #[error("{path}: sequence name {name:?} is not a number; expected <CLASS>/<n>/ or <CLASS>/<n>.npy")]
    BadSequence { path: String, name: String },
    #[error("{path}: frame file name {name:?} is not <number>.npy")]
    BadFrameName { path: String, name: String },
    #[error("{path}: frame {frame} appears twice ({first} and {second})")]
    DuplicateFrame {
        path: String,
        frame: usize,
        first: String,
        second: String,
    },
    #[error("{path}: sequence folder holds no frame files; expected 0.npy, 1.npy, ...")]
    EmptyClip { path: String },
    #[error("{path}: clip has {found} frames; the crop length policy needs at least {expected}")]
    ClipTooShort {
        path: String,
        found: usize,
        expected: usize,
    },
    #[error("{path}: no class folders and no streams/ found; expected <root>/<CLASS>/<seq>/<frame>.npy")]
    NoData { path: String },
    #[error("{path}: not a directory")]
    NotADirectory { path: String },
    #[error("{path}: recording has no ground-truth {expected}")]
    MissingCsv { path: String, expected: String },
    #[error("{path} line {line}: {reason}")]
    Csv { path: String, line: u64, reason: String },
    #[error("{path}: expected keypoints: a (N, F) .npy recording or a clip directory of <frame>.npy files")]
    NotKeypoints { path: String },
}

impl Sdg11Error {
    /// The file or folder (relative to the data root) the error is about.
    pub fn path(&self) -> &str {
        use Sdg11Error::*;
        match self {
            Io { path, .. }
            | EmptyFile { path }
            | NotNpy { path, .. }
            | Truncated { path, .. }
            | SizeMismatch { path, .. }
            | BadHeader { path, .. }
            | Dtype { path, .. }
            | Shape { path, .. }
            | Frame { path, .. }
            | MixedFeatureSize { path, .. }
            | UnknownClass { path, .. }
            | EmptyClass { path }
            | BadSequence { path, .. }
            | BadFrameName { path, .. }
            | DuplicateFrame { path, .. }
            | EmptyClip { path }
            | ClipTooShort { path, .. }
            | NoData { path }
            | NotADirectory { path }
            | MissingCsv { path, .. }
            | Csv { path, .. }
            | NotKeypoints { path } => path,
        }
    }

    /// The message without the leading path, for reports that list the path separately.
    pub fn reason(&self) -> String {
        let full = self.to_string();
        let path = self.path();
        full.strip_prefix(path)
            .map(|rest| rest.trim_start_matches(':').trim_start().to_string())
            .unwrap_or(full)
    }
}
