//! Video in and out (feature `video`): OpenCV frame sources, MediaPipe 0.10.18's pose and hand models on
//! ONNX Runtime (converted by `scripts/setup-vision.sh`), keypoint frames in the 225 / 126 layouts, and
//! annotated output (a file, or RTP H.264 sent live).
//!
//! Two extractors rebuild MediaPipe's graphs around the models (see `docs/vision.md`):
//! - [`Holistic`]: pose detector -> pose landmarks (full model, heatmap refinement) -> hand regions
//!   from the pose wrist/index/pinky, refined by hand_recrop -> hand landmarks;
//! - [`Hands`]: palm detector (SSD anchors, weighted NMS) -> hand landmarks.
//!
//! Both run in video mode (the previous frame's landmarks seed the next crop; detectors rerun only when
//! tracking is lost) or static-image mode (every frame from scratch), optionally with One-Euro landmark
//! smoothing.

pub mod anchors;
pub mod capture;
pub mod detect;
pub mod extract;
pub mod hand;
pub mod hands;
pub mod holistic;
pub mod latency;
pub mod ort_model;
pub mod overlay;
pub mod pose;
pub mod roi;
pub mod smoothing;
pub mod source;
pub mod stream_out;
pub mod tensor;

use std::path::PathBuf;

pub use capture::{Capture, CaptureStats, Captured};
pub use extract::{ExtractOptions, ExtractReport, Extractor, extract_folder, extract_video};
pub use hands::Hands;
pub use holistic::Holistic;
pub use latency::{Latency, LatencySummary};
pub use ort_model::default_model_dir;
pub use overlay::{AnnotatedWriter, Annotation, draw_annotation, draw_skeleton};
pub use source::{FrameSource, SourceSpec};
pub use stream_out::{RtpWriter, StreamTarget};

/// Why video input or keypoint extraction failed.
#[derive(Debug, thiserror::Error)]
pub enum VisionError {
    #[error(
        "model file {path} is missing; run scripts/setup-vision.sh to convert MediaPipe's models (or set \
         DIVERLINK_MEDIAPIPE_DIR)"
    )]
    MissingModel { path: PathBuf },
    #[error("cannot load model {path}: {reason}")]
    Model { path: PathBuf, reason: String },
    #[error("ONNX Runtime: {0}")]
    Runtime(String),
    #[error("model output has {found} values, expected {expected} ({what})")]
    OutputShape {
        what: &'static str,
        expected: usize,
        found: usize,
    },
    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
    #[error("source {spec}: expected {expected}")]
    BadSource { spec: String, expected: String },
    #[error("cannot open {what}: {reason}")]
    Open { what: String, reason: String },
    #[error("frame is {found}; expected an 8-bit 3-channel (BGR) image")]
    BadFrame { found: String },
    #[error("a region of interest collapsed to zero size")]
    DegenerateRoi,
    #[error("stream target {target}: expected rtp://HOST:PORT or udp://HOST:PORT, HOST an IP address")]
    BadStreamTarget { target: String },
    #[error("cannot stream to {target}: {reason}")]
    StreamOut { target: String, reason: String },
    #[error("cannot write {path}: {reason}")]
    Write { path: PathBuf, reason: String },
}

/// Which keypoint extractor, and so which frame layout (225 or 126 values).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Mode {
    /// Pose + both hands from the pose (225 values), as the paper's Holistic extraction.
    #[default]
    Holistic,
    /// Palm detector + hand landmarks (126 values).
    Hands,
}

impl Mode {
    pub fn layout(self) -> crate::keypoints::Layout {
        match self {
            Mode::Holistic => crate::keypoints::Layout::Holistic,
            Mode::Hands => crate::keypoints::Layout::Hands,
        }
    }
}

/// Options shared by both extractors.
#[derive(Debug, Clone, PartialEq)]
pub struct PipelineOptions {
    /// Folder with the converted models and manifest.json.
    pub model_dir: PathBuf,
    /// Every frame from scratch (image folders) instead of tracking (video).
    pub static_image_mode: bool,
    /// Minimum detector score (MediaPipe's min_detection_confidence).
    pub min_detection_confidence: f32,
    /// Minimum landmark presence to keep tracking (MediaPipe's min_tracking_confidence).
    pub min_tracking_confidence: f32,
    /// One-Euro landmark smoothing in video mode (None: raw landmarks, least lag).
    pub smoothing: Option<smoothing::OneEuroParams>,
    /// ONNX Runtime intra-op threads per model.
    pub threads: usize,
    /// Hand landmark model variant for Hands mode (Holistic uses the full one, as MediaPipe does).
    pub lite_hands: bool,
    /// Holistic: run the two hands of a frame at once, on two threads (same models and results as one
    /// after the other; only the time changes).
    pub parallel_hands: bool,
    /// Holistic: ONNX Runtime intra-op threads of the pose models (None: `threads`). The pose runs
    /// before the hands, alone, so on two cores it can take both while the hands take one each
    /// (default: two when the machine has two cores or more).
    pub pose_threads: Option<usize>,
}

impl Default for PipelineOptions {
    fn default() -> Self {
        PipelineOptions {
            model_dir: default_model_dir(),
            static_image_mode: false,
            min_detection_confidence: 0.5,
            min_tracking_confidence: 0.5,
            smoothing: None,
            threads: 1,
            lite_hands: false,
            parallel_hands: true,
            pose_threads: std::thread::available_parallelism().ok().map(|n| n.get().min(2)),
        }
    }
}

/// A landmark in normalised image coordinates with MediaPipe's visibility and presence (1 for hands).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Landmark {
    pub x: f32,
    pub y: f32,
    pub z: f32,
    pub visibility: f32,
    pub presence: f32,
}

/// Everything one frame produced: the layout frame plus the details the overlay and tests use.
#[derive(Debug, Clone, PartialEq)]
pub struct Extraction {
    pub frame: crate::keypoints::Frame,
    /// 33 pose landmarks (Holistic, when found).
    pub pose: Option<Vec<Landmark>>,
    /// Left then right hand (the person's own left and right), 21 landmarks each.
    pub hands: [Option<hand::HandLandmarks>; 2],
}

/// Convert a BGR frame from OpenCV into the RGB image the models expect, checking its type.
pub fn to_rgb(bgr: &opencv::core::Mat, rgb: &mut opencv::core::Mat) -> Result<(), VisionError> {
    use opencv::prelude::*;
    if bgr.typ() != opencv::core::CV_8UC3 || bgr.empty() {
        return Err(VisionError::BadFrame {
            found: format!("{}x{} type {}", bgr.cols(), bgr.rows(), bgr.typ()),
        });
    }
    opencv::imgproc::cvt_color_def(bgr, rgb, opencv::imgproc::COLOR_BGR2RGB)?;
    Ok(())
}
