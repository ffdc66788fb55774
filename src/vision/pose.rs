//! MediaPipe Pose (full model): detector -> ROI, landmarks with heatmap refinement, tracking ROI.

use std::f32::consts::FRAC_PI_2;
use std::path::Path;

use opencv::core::Mat;
use opencv::prelude::*;

use super::anchors::{self, Anchor};
use super::detect::{self, Detection};
use super::ort_model::OrtModel;
use super::roi::{ImageSize, NormRect, RectTransform, alignment_rect, full_image};
use super::tensor::{Border, Cropper, TensorSpec};
use super::{Landmark, VisionError};

/// 33 pose landmarks plus two auxiliary ones (body centre and scale) and 4 unused, as the model outputs.
pub const MODEL_LANDMARKS: usize = 39;
pub const POSE_LANDMARKS: usize = 33;

const DETECTOR_INPUT: TensorSpec = TensorSpec {
    width: 224,
    height: 224,
    range: (-1.0, 1.0),
    border: Border::Zero,
};
const LANDMARK_INPUT: TensorSpec = TensorSpec {
    width: 256,
    height: 256,
    range: (0.0, 1.0),
    border: Border::Replicate,
};
/// Detection / aux landmarks -> ROI: 1.25x, square.
const ROI_TRANSFORM: RectTransform = RectTransform::new(1.25, 0.0);
const HEATMAP_SIZE: usize = 64;
const HEATMAP_KERNEL: usize = 7;
const HEATMAP_MIN_CONFIDENCE: f32 = 0.5;

/// pose_detection.onnx with its anchors.
pub struct PoseDetector {
    model: OrtModel,
    anchors: Vec<Anchor>,
    cropper: Cropper,
    min_score: f32,
}

impl PoseDetector {
    pub fn load(dir: &Path, threads: usize, min_score: f32) -> Result<PoseDetector, VisionError> {
        Ok(PoseDetector {
            model: OrtModel::load(dir, "pose_detection", [1, 224, 224, 3], threads)?,
            anchors: anchors::generate(&anchors::POSE),
            cropper: Cropper::default(),
            min_score,
        })
    }

    /// The best person detection in image coordinates, if any.
    pub fn detect(&mut self, rgb: &Mat) -> Result<Option<Detection>, VisionError> {
        let prepared = self.cropper.prepare(rgb, full_image(), &DETECTOR_INPUT)?;
        let out = self.model.run(&prepared.data)?;
        let (boxes, scores) = two_outputs(&out, self.anchors.len(), 12, "pose_detection")?;
        let opts = detect::DecodeOptions {
            min_score: self.min_score,
            ..detect::POSE_DECODE
        };
        let dets = detect::decode(boxes, scores, &self.anchors, &opts);
        let mut best = detect::weighted_nms(dets, detect::NMS_IOU, 1);
        Ok(best.pop().map(|mut d| {
            d.remove_letterbox(&prepared.padding);
            d
        }))
    }
}

/// The detector's first two outputs checked against the expected sizes.
pub(super) fn two_outputs<'a>(
    out: &'a [Vec<f32>],
    anchors: usize,
    coords: usize,
    what: &'static str,
) -> Result<(&'a [f32], &'a [f32]), VisionError> {
    let (Some(boxes), Some(scores)) = (out.first(), out.get(1)) else {
        return Err(VisionError::OutputShape {
            what,
            expected: 2,
            found: out.len(),
        });
    };
    if boxes.len() != anchors * coords {
        return Err(VisionError::OutputShape {
            what,
            expected: anchors * coords,
            found: boxes.len(),
        });
    }
    if scores.len() != anchors {
        return Err(VisionError::OutputShape {
            what,
            expected: anchors,
            found: scores.len(),
        });
    }
    Ok((boxes, scores))
}

/// Person detection -> pose landmark ROI: centred on keypoint 0 (hips), size from keypoint 1, upright.
pub fn detection_roi(d: &Detection, image: ImageSize) -> NormRect {
    let (c, s) = (d.keypoints[0], d.keypoints[1]);
    alignment_rect(c, s, FRAC_PI_2, image).transform(&ROI_TRANSFORM, image)
}

/// Landmarks of one person: 39 landmarks in image coordinates and the pose presence score.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseLandmarks {
    pub landmarks: Vec<Landmark>,
    pub score: f32,
    pub roi: NormRect,
}

impl PoseLandmarks {
    /// ROI for the next frame from the auxiliary landmarks 33 (centre) and 34 (scale).
    pub fn tracking_roi(&self, image: ImageSize) -> NormRect {
        let (c, s) = (self.landmarks[33], self.landmarks[34]);
        alignment_rect((c.x, c.y), (s.x, s.y), FRAC_PI_2, image).transform(&ROI_TRANSFORM, image)
    }
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// pose_landmark_full.onnx.
pub struct PoseLandmarker {
    model: OrtModel,
    cropper: Cropper,
}

impl PoseLandmarker {
    pub fn load(dir: &Path, threads: usize) -> Result<PoseLandmarker, VisionError> {
        Ok(PoseLandmarker {
            model: OrtModel::load(dir, "pose_landmark_full", [1, 256, 256, 3], threads)?,
            cropper: Cropper::default(),
        })
    }

    /// Landmarks inside `roi`, whatever the presence score (the caller thresholds it).
    pub fn run(&mut self, rgb: &Mat, roi: NormRect) -> Result<PoseLandmarks, VisionError> {
        let prepared = self.cropper.prepare(rgb, roi, &LANDMARK_INPUT)?;
        let out = self.model.run(&prepared.data)?;
        let what = "pose_landmark_full";
        let raw = out.first().ok_or(VisionError::OutputShape {
            what,
            expected: 5,
            found: 0,
        })?;
        if raw.len() != MODEL_LANDMARKS * 5 {
            return Err(VisionError::OutputShape {
                what,
                expected: MODEL_LANDMARKS * 5,
                found: raw.len(),
            });
        }
        let score = out.get(1).and_then(|v| v.first().copied()).unwrap_or(0.0);
        let heatmap = out.get(3).map(Vec::as_slice).unwrap_or(&[]);
        let size = LANDMARK_INPUT.width as f32;
        let mut lms: Vec<Landmark> = raw
            .chunks_exact(5)
            .map(|p| Landmark {
                x: p[0] / size,
                y: p[1] / size,
                z: p[2] / size,
                visibility: sigmoid(p[3]),
                presence: sigmoid(p[4]),
            })
            .collect();
        if heatmap.len() == HEATMAP_SIZE * HEATMAP_SIZE * MODEL_LANDMARKS {
            refine_from_heatmap(&mut lms, heatmap);
        }
        let rect = prepared.rect;
        for lm in &mut lms {
            let (x, y) = super::roi::remove_letterbox(lm.x, lm.y, &prepared.padding);
            let (px, py) = rect.project(x, y);
            lm.x = px;
            lm.y = py;
            lm.z *= rect.width;
        }
        Ok(PoseLandmarks {
            landmarks: lms,
            score,
            roi,
        })
    }
}

/// RefineLandmarksFromHeatmapCalculator: move each landmark to the confidence-weighted mean of the 7x7
/// heatmap window around it, when the window holds a confident cell. No half-pixel offset (as MediaPipe).
fn refine_from_heatmap(lms: &mut [Landmark], heatmap: &[f32]) {
    let (hw, hh, ch) = (HEATMAP_SIZE as i32, HEATMAP_SIZE as i32, MODEL_LANDMARKS);
    let offset = ((HEATMAP_KERNEL - 1) / 2) as i32;
    for (i, lm) in lms.iter_mut().enumerate() {
        let col = (lm.x * hw as f32) as i32;
        let row = (lm.y * hh as f32) as i32;
        if col < 0 || col >= hw || row < 0 || row >= hh {
            continue;
        }
        let (mut sum, mut wc, mut wr, mut max) = (0.0f32, 0.0f32, 0.0f32, 0.0f32);
        for r in (row - offset).max(0)..(row + offset + 1).min(hh) {
            for c in (col - offset).max(0)..(col + offset + 1).min(hw) {
                let conf = sigmoid(heatmap[((r * hw + c) as usize) * ch + i]);
                sum += conf;
                max = max.max(conf);
                wc += c as f32 * conf;
                wr += r as f32 * conf;
            }
        }
        if max >= HEATMAP_MIN_CONFIDENCE && sum > 0.0 {
            lm.x = wc / hw as f32 / sum;
            lm.y = wr / hh as f32 / sum;
        }
    }
}

/// Image size of an OpenCV frame.
pub fn image_size(m: &Mat) -> ImageSize {
    ImageSize {
        width: m.cols(),
        height: m.rows(),
    }
}
