//! Hands extraction (palm detector + hand landmarks), as MediaPipe's hand_landmark_tracking graph with
//! two hands: 126-value frames.
//!
//! Slots follow the person's own hands, as Holistic's do. MediaPipe labels handedness assuming a mirrored
//! selfie image, so on an unmirrored camera image its label "Left" is the person's right hand: a hand
//! labelled "Left" goes into the right-hand slot and "Right" into the left-hand slot (checked against
//! Holistic on the parity photographs). When both hands get the same label, the more confident one keeps
//! the labelled slot.

use opencv::core::Mat;

use super::hand::{HandLandmarker, HandLandmarks, PalmDetector, palm_roi};
use super::pose::image_size;
use super::roi::{NormRect, iou};
use super::smoothing::LandmarkSmoother;
use super::{Extraction, PipelineOptions, VisionError};
use crate::keypoints::{Frame, Layout, Part};

/// Hands tracked at most.
pub const MAX_HANDS: usize = 2;
/// AssociationNormRectCalculator: a palm ROI overlapping a tracked hand's ROI this much is the same hand.
const SAME_HAND_IOU: f32 = 0.5;

/// The Hands extractor, with its tracking state.
pub struct Hands {
    opts: PipelineOptions,
    palm: PalmDetector,
    hand: HandLandmarker,
    tracked: Vec<HandLandmarks>,
    smoothers: [LandmarkSmoother; 2],
    /// Frames on which the palm detector ran.
    pub detector_runs: u64,
}

/// Axis-aligned bounds of a rect ignoring rotation (as AssociationNormRectCalculator compares them).
fn plain_bounds(r: &NormRect) -> [f32; 4] {
    [
        r.x_center - r.width / 2.0,
        r.y_center - r.height / 2.0,
        r.x_center + r.width / 2.0,
        r.y_center + r.height / 2.0,
    ]
}

impl Hands {
    pub fn new(opts: PipelineOptions) -> Result<Hands, VisionError> {
        let dir = opts.model_dir.clone();
        let smooth = opts
            .smoothing
            .unwrap_or(super::smoothing::OneEuroParams::MEDIAPIPE_POSE);
        Ok(Hands {
            palm: PalmDetector::load(&dir, opts.lite_hands, opts.threads, opts.min_detection_confidence)?,
            hand: HandLandmarker::load(&dir, opts.lite_hands, opts.threads)?,
            tracked: Vec::new(),
            smoothers: [LandmarkSmoother::new(smooth), LandmarkSmoother::new(smooth)],
            detector_runs: 0,
            opts,
        })
    }

    pub fn reset(&mut self) {
        self.tracked.clear();
        for s in &mut self.smoothers {
            s.reset();
        }
    }

    /// Every hand found in `rgb` (not assigned to slots), best palm first.
    pub fn detect_hands(&mut self, rgb: &Mat) -> Result<Vec<HandLandmarks>, VisionError> {
        let image = image_size(rgb);
        let tracking = !self.opts.static_image_mode;
        let tracked_rois: Vec<NormRect> = if tracking {
            self.tracked.iter().map(|h| h.tracking_roi(image)).collect()
        } else {
            Vec::new()
        };
        let mut rois = Vec::new();
        if tracked_rois.len() < MAX_HANDS {
            self.detector_runs += 1;
            for d in self.palm.detect(rgb, MAX_HANDS)? {
                let roi = palm_roi(&d, image);
                let same = tracked_rois
                    .iter()
                    .any(|t| iou(plain_bounds(t), plain_bounds(&roi)) > SAME_HAND_IOU);
                if !same {
                    rois.push(roi);
                }
            }
        }
        rois.extend(tracked_rois);
        let mut found = Vec::new();
        for roi in rois {
            let h = self.hand.run(rgb, roi)?;
            if h.score >= self.opts.min_tracking_confidence {
                found.push(h);
            }
        }
        found.truncate(MAX_HANDS);
        self.tracked = if tracking { found.clone() } else { Vec::new() };
        Ok(found)
    }

    pub fn process_rgb(&mut self, rgb: &Mat, t: f64) -> Result<Extraction, VisionError> {
        let found = self.detect_hands(rgb)?;
        let mut slots: [Option<HandLandmarks>; 2] = [None, None];
        let mut order: Vec<HandLandmarks> = found;
        // Most confident handedness first, so it keeps its labelled slot.
        order.sort_by(|a, b| {
            (b.handedness_left - 0.5)
                .abs()
                .total_cmp(&(a.handedness_left - 0.5).abs())
        });
        for h in order {
            let labelled = if h.handedness_left > 0.5 { 1 } else { 0 };
            let slot = if slots[labelled].is_none() {
                labelled
            } else {
                1 - labelled
            };
            slots[slot] = Some(h);
        }
        let mut frame = Frame::empty(Layout::Hands);
        for (i, slot) in slots.iter_mut().enumerate() {
            match slot {
                Some(h) => {
                    if !self.opts.static_image_mode && self.opts.smoothing.is_some() {
                        self.smoothers[i].apply(&mut h.landmarks, t);
                    }
                    let part = if i == 0 { Part::LeftHand } else { Part::RightHand };
                    let v: Vec<f32> = h.landmarks.iter().flatten().copied().collect();
                    frame.set_part(part, &v);
                }
                None => self.smoothers[i].reset(),
            }
        }
        Ok(Extraction {
            frame,
            pose: None,
            hands: slots,
        })
    }
}
