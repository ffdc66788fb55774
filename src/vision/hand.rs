//! MediaPipe hand models: palm detector -> ROI, hand landmarks, ROIs from landmarks, and Holistic's
//! pose-guided hand ROI refined by hand_recrop.

use std::f32::consts::FRAC_PI_2;
use std::path::Path;

use opencv::core::Mat;

use super::anchors::{self, Anchor};
use super::detect::{self, Detection};
use super::ort_model::OrtModel;
use super::pose::two_outputs;
use super::roi::{
    ImageSize, NormRect, RectTransform, alignment_rect, full_image, remove_letterbox, rotation_to_target,
};
use super::tensor::{Border, Cropper, TensorSpec};
use super::{Landmark, VisionError};

pub const HAND_LANDMARKS: usize = 21;

const PALM_INPUT: TensorSpec = TensorSpec {
    width: 192,
    height: 192,
    range: (0.0, 1.0),
    border: Border::Zero,
};
const HAND_INPUT: TensorSpec = TensorSpec {
    width: 224,
    height: 224,
    range: (0.0, 1.0),
    border: Border::Replicate,
};
const RECROP_INPUT: TensorSpec = TensorSpec {
    width: 256,
    height: 256,
    range: (0.0, 1.0),
    border: Border::Replicate,
};
/// Palm detection -> hand ROI: 2.6x, moved half a box towards the fingers, square.
const PALM_TO_ROI: RectTransform = RectTransform::new(2.6, -0.5);
/// Hand landmarks -> next frame's ROI.
const LANDMARKS_TO_ROI: RectTransform = RectTransform::new(2.0, -0.1);
/// Pose wrist/index/pinky -> hand_recrop input region.
const POSE_TO_RECROP: RectTransform = RectTransform::new(2.7, -0.1);
/// hand_recrop output -> hand landmark ROI.
const RECROP_TO_ROI: RectTransform = RectTransform::new(1.0, -0.1);
/// hand_landmark's z is scaled by 1/0.4 (TensorsToLandmarks normalize_z).
const Z_NORMALIZE: f32 = 0.4;

/// One hand's landmarks in image coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct HandLandmarks {
    pub landmarks: [[f32; 3]; HAND_LANDMARKS],
    /// Hand presence probability.
    pub score: f32,
    /// The model's handedness probability for MediaPipe's label "Left" (which, as MediaPipe assumes a
    /// mirrored selfie image, is the person's right hand in an unmirrored camera image).
    pub handedness_left: f32,
    pub roi: NormRect,
}

impl HandLandmarks {
    /// ROI for the next frame (HandLandmarksToRect + 2x, shift -0.1, square).
    pub fn tracking_roi(&self, image: ImageSize) -> NormRect {
        super::roi::hand_landmarks_rect(&self.landmarks, image).transform(&LANDMARKS_TO_ROI, image)
    }

    pub fn as_landmarks(&self) -> Vec<Landmark> {
        self.landmarks
            .iter()
            .map(|p| Landmark {
                x: p[0],
                y: p[1],
                z: p[2],
                visibility: 1.0,
                presence: 1.0,
            })
            .collect()
    }
}

/// palm_detection (full or lite) with its anchors.
pub struct PalmDetector {
    model: OrtModel,
    anchors: Vec<Anchor>,
    cropper: Cropper,
    min_score: f32,
}

impl PalmDetector {
    pub fn load(dir: &Path, lite: bool, threads: usize, min_score: f32) -> Result<PalmDetector, VisionError> {
        let name = if lite {
            "palm_detection_lite"
        } else {
            "palm_detection_full"
        };
        Ok(PalmDetector {
            model: OrtModel::load(dir, name, [1, 192, 192, 3], threads)?,
            anchors: anchors::generate(&anchors::PALM),
            cropper: Cropper::default(),
            min_score,
        })
    }

    /// Up to `max` palms, best first, in image coordinates.
    pub fn detect(&mut self, rgb: &Mat, max: usize) -> Result<Vec<Detection>, VisionError> {
        let prepared = self.cropper.prepare(rgb, full_image(), &PALM_INPUT)?;
        let out = self.model.run(&prepared.data)?;
        let (boxes, scores) = two_outputs(&out, self.anchors.len(), 18, "palm_detection")?;
        let opts = detect::DecodeOptions {
            min_score: self.min_score,
            ..detect::PALM_DECODE
        };
        let mut dets = detect::weighted_nms(
            detect::decode(boxes, scores, &self.anchors, &opts),
            detect::NMS_IOU,
            0,
        );
        dets.truncate(max);
        for d in &mut dets {
            d.remove_letterbox(&prepared.padding);
        }
        Ok(dets)
    }
}

/// Palm -> hand ROI: the box, rotated so that wrist (keypoint 0) -> middle finger base (keypoint 2)
/// points up, enlarged 2.6x towards the fingers.
pub fn palm_roi(d: &Detection, image: ImageSize) -> NormRect {
    let (x0, y0) = (d.keypoints[0].0 * image.w(), d.keypoints[0].1 * image.h());
    let (x1, y1) = (d.keypoints[2].0 * image.w(), d.keypoints[2].1 * image.h());
    let rect = NormRect {
        x_center: (d.bbox[0] + d.bbox[2]) / 2.0,
        y_center: (d.bbox[1] + d.bbox[3]) / 2.0,
        width: d.bbox[2] - d.bbox[0],
        height: d.bbox[3] - d.bbox[1],
        rotation: rotation_to_target((x0, y0), (x1, y1), FRAC_PI_2),
    };
    rect.transform(&PALM_TO_ROI, image)
}

/// Holistic: the region hand_recrop searches, from the pose wrist, pinky and index landmarks.
pub fn pose_hand_roi(wrist: &Landmark, pinky: &Landmark, index: &Landmark, image: ImageSize) -> NormRect {
    let (iw, ih) = (image.w(), image.h());
    let (xw, yw) = (wrist.x * iw, wrist.y * ih);
    let xm = (2.0 * index.x * iw + pinky.x * iw) / 3.0;
    let ym = (2.0 * index.y * ih + pinky.y * ih) / 3.0;
    let size = ((xm - xw).powi(2) + (ym - yw).powi(2)).sqrt() * 2.0;
    let rect = NormRect {
        x_center: xm / iw,
        y_center: ym / ih,
        width: size / iw,
        height: size / ih,
        rotation: rotation_to_target((xw, yw), (xm, ym), FRAC_PI_2),
    };
    rect.transform(&POSE_TO_RECROP, image)
}

/// hand_recrop.onnx: predicts a better hand ROI inside the pose-guided one.
pub struct HandRecrop {
    model: OrtModel,
    cropper: Cropper,
}

impl HandRecrop {
    pub fn load(dir: &Path, threads: usize) -> Result<HandRecrop, VisionError> {
        Ok(HandRecrop {
            model: OrtModel::load(dir, "hand_recrop", [1, 256, 256, 3], threads)?,
            cropper: Cropper::default(),
        })
    }

    pub fn run(&mut self, rgb: &Mat, roi: NormRect) -> Result<NormRect, VisionError> {
        let image = super::pose::image_size(rgb);
        let prepared = self.cropper.prepare(rgb, roi, &RECROP_INPUT)?;
        let out = self.model.run(&prepared.data)?;
        let raw = out.first().map(Vec::as_slice).unwrap_or(&[]);
        if raw.len() != 4 {
            return Err(VisionError::OutputShape {
                what: "hand_recrop",
                expected: 4,
                found: raw.len(),
            });
        }
        let size = RECROP_INPUT.width as f32;
        let pt = |i: usize| {
            let (x, y) = remove_letterbox(raw[2 * i] / size, raw[2 * i + 1] / size, &prepared.padding);
            prepared.rect.project(x, y)
        };
        let (center, scale) = (pt(0), pt(1));
        Ok(alignment_rect(center, scale, -FRAC_PI_2, image).transform(&RECROP_TO_ROI, image))
    }
}

/// hand_landmark (full or lite).
pub struct HandLandmarker {
    model: OrtModel,
    cropper: Cropper,
}

impl HandLandmarker {
    pub fn load(dir: &Path, lite: bool, threads: usize) -> Result<HandLandmarker, VisionError> {
        let name = if lite {
            "hand_landmark_lite"
        } else {
            "hand_landmark_full"
        };
        Ok(HandLandmarker {
            model: OrtModel::load(dir, name, [1, 224, 224, 3], threads)?,
            cropper: Cropper::default(),
        })
    }

    /// Landmarks inside `roi`, whatever the presence score (the caller thresholds it).
    pub fn run(&mut self, rgb: &Mat, roi: NormRect) -> Result<HandLandmarks, VisionError> {
        let prepared = self.cropper.prepare(rgb, roi, &HAND_INPUT)?;
        let out = self.model.run(&prepared.data)?;
        let what = "hand_landmark";
        let raw = out.first().map(Vec::as_slice).unwrap_or(&[]);
        if raw.len() != HAND_LANDMARKS * 3 {
            return Err(VisionError::OutputShape {
                what,
                expected: HAND_LANDMARKS * 3,
                found: raw.len(),
            });
        }
        let score = out.get(1).and_then(|v| v.first().copied()).unwrap_or(0.0);
        let handedness_left = out.get(2).and_then(|v| v.first().copied()).unwrap_or(0.5);
        let size = HAND_INPUT.width as f32;
        let rect = prepared.rect;
        let mut landmarks = [[0.0f32; 3]; HAND_LANDMARKS];
        for (dst, p) in landmarks.iter_mut().zip(raw.chunks_exact(3)) {
            let (x, y) = remove_letterbox(p[0] / size, p[1] / size, &prepared.padding);
            let (px, py) = rect.project(x, y);
            *dst = [px, py, p[2] / size / Z_NORMALIZE * rect.width];
        }
        Ok(HandLandmarks {
            landmarks,
            score,
            handedness_left,
            roi,
        })
    }
}
