//! Holistic extraction (pose + both hands from the pose), as MediaPipe's holistic_landmark graph without
//! the face branch: 225-value frames.

use opencv::core::Mat;

use super::hand::{HandLandmarker, HandLandmarks, HandRecrop, pose_hand_roi};
use super::pose::{POSE_LANDMARKS, PoseDetector, PoseLandmarker, detection_roi, image_size};
use super::roi::{ImageSize, NormRect};
use super::smoothing::LandmarkSmoother;
use super::{Extraction, Landmark, PipelineOptions, VisionError};
use crate::keypoints::{Frame, Layout, Part};

/// Hand landmarks are predicted only where the pose wrist is at least this visible.
const WRIST_VISIBILITY: f32 = 0.1;
/// Hand presence needed to report a hand.
const HAND_PRESENCE: f32 = 0.5;
/// RoiTrackingCalculator limits in Holistic's hand tracking: rotation (degrees), translation and scale
/// relative to the re-crop rect, and the margin by which previous landmarks must lie inside it.
const TRACK_ROTATION_DEG: f32 = 40.0;
const TRACK_TRANSLATION: f32 = 0.2;
const TRACK_SCALE: f32 = 0.4;
const TRACK_LANDMARK_MARGIN: f32 = -0.2;

/// Pose wrist, pinky and index landmarks of the person's left and right hand.
const HAND_POSE_POINTS: [[usize; 3]; 2] = [[15, 17, 19], [16, 18, 20]];

/// The Holistic extractor, with its tracking state.
pub struct Holistic {
    opts: PipelineOptions,
    detector: PoseDetector,
    pose: PoseLandmarker,
    pose_roi: Option<NormRect>,
    pose_smoother: LandmarkSmoother,
    /// The person's left and right hand. Each has its own model sessions, so that the two hands of a
    /// frame can run at once on two cores (they depend only on the pose, not on each other).
    hands: [HandBranch; 2],
    /// Frames on which the pose detector ran (the rest were tracked).
    pub detector_runs: u64,
}

/// One hand of Holistic: pose-guided re-crop, landmarks, tracking and smoothing.
struct HandBranch {
    recrop: HandRecrop,
    hand: HandLandmarker,
    prev: Option<HandLandmarks>,
    smoother: LandmarkSmoother,
}

impl Holistic {
    pub fn new(opts: PipelineOptions) -> Result<Holistic, VisionError> {
        let dir = opts.model_dir.clone();
        let t = opts.threads;
        let pt = opts.pose_threads.unwrap_or(t);
        let smooth = opts
            .smoothing
            .unwrap_or(super::smoothing::OneEuroParams::MEDIAPIPE_POSE);
        Ok(Holistic {
            detector: PoseDetector::load(&dir, pt, opts.min_detection_confidence)?,
            pose: PoseLandmarker::load(&dir, pt)?,
            pose_roi: None,
            pose_smoother: LandmarkSmoother::new(smooth),
            hands: [
                HandBranch::load(&dir, t, smooth)?,
                HandBranch::load(&dir, t, smooth)?,
            ],
            detector_runs: 0,
            opts,
        })
    }

    /// Forget tracking (a new video starts).
    pub fn reset(&mut self) {
        self.pose_roi = None;
        self.pose_smoother.reset();
        for h in &mut self.hands {
            h.reset();
        }
    }

    /// One RGB frame.
    pub fn process_rgb(&mut self, rgb: &Mat, t: f64) -> Result<Extraction, VisionError> {
        let image = image_size(rgb);
        let tracking = !self.opts.static_image_mode;
        let mut result = Extraction {
            frame: Frame::empty(Layout::Holistic),
            pose: None,
            hands: [None, None],
        };
        let roi = match self.pose_roi.filter(|_| tracking) {
            Some(roi) => roi,
            None => {
                self.detector_runs += 1;
                match self.detector.detect(rgb)? {
                    Some(d) => detection_roi(&d, image),
                    None => {
                        self.reset();
                        return Ok(result);
                    }
                }
            }
        };
        let pose = self.pose.run(rgb, roi)?;
        if pose.score < self.opts.min_tracking_confidence {
            self.reset();
            return Ok(result);
        }
        self.pose_roi = Some(pose.tracking_roi(image));
        let mut body: Vec<Landmark> = pose.landmarks[..POSE_LANDMARKS].to_vec();
        if tracking && self.opts.smoothing.is_some() {
            let mut pts: Vec<[f32; 3]> = body.iter().map(|l| [l.x, l.y, l.z]).collect();
            self.pose_smoother.apply(&mut pts, t);
            for (l, p) in body.iter_mut().zip(pts) {
                (l.x, l.y, l.z) = (p[0], p[1], p[2]);
            }
        }
        let values: Vec<f32> = body.iter().flat_map(|l| [l.x, l.y, l.z]).collect();
        result.frame.set_part(Part::Pose, &values);

        let hand_opts = HandOptions {
            tracking,
            smoothing: self.opts.smoothing.is_some(),
            image,
            t,
        };
        let [left, right] = &mut self.hands;
        let both_wrists = HAND_POSE_POINTS
            .iter()
            .all(|idx| body[idx[0]].visibility >= WRIST_VISIBILITY);
        let (left, right) = if self.opts.parallel_hands && both_wrists {
            // A hand whose wrist is hidden costs nothing, so a second thread only pays when both run.
            std::thread::scope(|s| {
                let l = s.spawn(|| left.run(rgb, &body, &HAND_POSE_POINTS[0], &hand_opts));
                let r = right.run(rgb, &body, &HAND_POSE_POINTS[1], &hand_opts);
                (
                    l.join()
                        .unwrap_or_else(|_| Err(VisionError::Runtime("left-hand thread panicked".into()))),
                    r,
                )
            })
        } else {
            (
                left.run(rgb, &body, &HAND_POSE_POINTS[0], &hand_opts),
                right.run(rgb, &body, &HAND_POSE_POINTS[1], &hand_opts),
            )
        };
        for (side, hand) in [left?, right?].into_iter().enumerate() {
            if let Some(h) = &hand {
                let part = if side == 0 {
                    Part::LeftHand
                } else {
                    Part::RightHand
                };
                let v: Vec<f32> = h.landmarks.iter().flatten().copied().collect();
                result.frame.set_part(part, &v);
            }
            result.hands[side] = hand;
        }
        result.pose = Some(body);
        Ok(result)
    }
}

/// What a hand branch needs to know about the frame.
struct HandOptions {
    tracking: bool,
    smoothing: bool,
    image: ImageSize,
    t: f64,
}

impl HandBranch {
    fn load(
        dir: &std::path::Path,
        threads: usize,
        smooth: super::smoothing::OneEuroParams,
    ) -> Result<HandBranch, VisionError> {
        Ok(HandBranch {
            recrop: HandRecrop::load(dir, threads)?,
            hand: HandLandmarker::load(dir, false, threads)?,
            prev: None,
            smoother: LandmarkSmoother::new(smooth),
        })
    }

    fn reset(&mut self) {
        self.prev = None;
        self.smoother.reset();
    }

    /// This hand in one frame: landmarks (smoothed when asked) or None, with the tracking state updated.
    fn run(
        &mut self,
        rgb: &Mat,
        body: &[Landmark],
        idx: &[usize; 3],
        o: &HandOptions,
    ) -> Result<Option<HandLandmarks>, VisionError> {
        match self.find(rgb, body, idx, o)? {
            Some(mut h) => {
                self.prev = Some(h.clone());
                if o.tracking && o.smoothing {
                    self.smoother.apply(&mut h.landmarks, o.t);
                }
                Ok(Some(h))
            }
            None => {
                self.reset();
                Ok(None)
            }
        }
    }

    fn find(
        &mut self,
        rgb: &Mat,
        body: &[Landmark],
        idx: &[usize; 3],
        o: &HandOptions,
    ) -> Result<Option<HandLandmarks>, VisionError> {
        let (wrist, pinky, index) = (&body[idx[0]], &body[idx[1]], &body[idx[2]]);
        if wrist.visibility < WRIST_VISIBILITY {
            return Ok(None);
        }
        let image = o.image;
        let recrop_roi = self.recrop.run(rgb, pose_hand_roi(wrist, pinky, index, image))?;
        let roi = match self.prev.as_ref().filter(|_| o.tracking) {
            Some(prev) => {
                let prev_roi = prev.tracking_roi(image);
                if keep_tracking(prev, &prev_roi, &recrop_roi, image) {
                    prev_roi
                } else {
                    recrop_roi
                }
            }
            None => recrop_roi,
        };
        let hand = self.hand.run(rgb, roi)?;
        Ok((hand.score >= HAND_PRESENCE).then_some(hand))
    }
}

/// RoiTrackingCalculator: keep the previous frame's hand rect unless the re-crop rect moved, turned or
/// grew beyond what the landmark model was trained to absorb, or the hand left the re-crop rect.
fn keep_tracking(prev: &HandLandmarks, prev_rect: &NormRect, recrop: &NormRect, image: ImageSize) -> bool {
    let (s, c) = (-recrop.rotation).sin_cos();
    let rot = |x: f32, y: f32| {
        let (px, py) = (x * image.w(), y * image.h());
        (px * c - py * s, px * s + py * c)
    };
    let (px, py) = rot(prev_rect.x_center, prev_rect.y_center);
    let (rx, ry) = rot(recrop.x_center, recrop.y_center);
    let (rw, rh) = (recrop.width * image.w(), recrop.height * image.h());
    let mut diff = (prev_rect.rotation - recrop.rotation).to_degrees();
    if diff > 180.0 {
        diff -= 360.0;
    }
    if diff < -180.0 {
        diff += 360.0;
    }
    let rect_ok = diff.abs() <= TRACK_ROTATION_DEG
        && (px - rx).abs() <= rw * TRACK_TRANSLATION
        && (py - ry).abs() <= rh * TRACK_TRANSLATION
        && (prev_rect.width * image.w() - rw).abs() <= rw * TRACK_SCALE
        && (prev_rect.height * image.h() - rh).abs() <= rh * TRACK_SCALE;
    let (hw, hh) = (
        rw * (1.0 + TRACK_LANDMARK_MARGIN) / 2.0,
        rh * (1.0 + TRACK_LANDMARK_MARGIN) / 2.0,
    );
    let inside = prev.landmarks.iter().all(|p| {
        let (x, y) = rot(p[0], p[1]);
        (rx - hw) < x && x < (rx + hw) && (ry - hh) < y && y < (ry + hh)
    });
    rect_ok && inside
}
