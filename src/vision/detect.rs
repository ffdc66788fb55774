//! SSD detector decoding (TensorsToDetectionsCalculator), weighted non-maximum suppression
//! (NonMaxSuppressionCalculator, WEIGHTED) and letterbox removal, as MediaPipe's palm and pose detectors
//! use them.

use super::anchors::Anchor;
use super::roi::{iou, remove_letterbox};

/// A detection in normalised coordinates of the detector input (or of the image after
/// [`Detection::remove_letterbox`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Detection {
    pub score: f32,
    /// xmin, ymin, xmax, ymax.
    pub bbox: [f32; 4],
    pub keypoints: Vec<(f32, f32)>,
}

/// Decoding options of one detector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DecodeOptions {
    pub num_coords: usize,
    pub num_keypoints: usize,
    /// x_scale = y_scale = w_scale = h_scale.
    pub scale: f32,
    pub score_clipping: f32,
    pub min_score: f32,
}

/// palm_detection: 18 values per anchor (box + 7 keypoints).
pub const PALM_DECODE: DecodeOptions = DecodeOptions {
    num_coords: 18,
    num_keypoints: 7,
    scale: 192.0,
    score_clipping: 100.0,
    min_score: 0.5,
};

/// pose_detection: 12 values per anchor (box + 4 keypoints).
pub const POSE_DECODE: DecodeOptions = DecodeOptions {
    num_coords: 12,
    num_keypoints: 4,
    scale: 224.0,
    score_clipping: 100.0,
    min_score: 0.5,
};

/// IoU above which weighted NMS merges detections.
pub const NMS_IOU: f32 = 0.3;

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// Decode raw boxes (`anchors.len() * num_coords`) and raw scores (`anchors.len()`) into detections whose
/// score passes `min_score`. Boxes are (x, y, w, h) offsets from the anchor centre in input pixels.
pub fn decode(boxes: &[f32], scores: &[f32], anchors: &[Anchor], opts: &DecodeOptions) -> Vec<Detection> {
    let mut out = Vec::new();
    let n = anchors.len().min(scores.len()).min(boxes.len() / opts.num_coords);
    for i in 0..n {
        let raw = scores[i].clamp(-opts.score_clipping, opts.score_clipping);
        let score = sigmoid(raw);
        if score < opts.min_score {
            continue;
        }
        let b = &boxes[i * opts.num_coords..(i + 1) * opts.num_coords];
        let a = anchors[i];
        let xc = b[0] / opts.scale + a.x;
        let yc = b[1] / opts.scale + a.y;
        let w = b[2] / opts.scale;
        let h = b[3] / opts.scale;
        if w < 0.0 || h < 0.0 {
            continue;
        }
        let keypoints = (0..opts.num_keypoints)
            .map(|k| {
                (
                    b[4 + 2 * k] / opts.scale + a.x,
                    b[4 + 2 * k + 1] / opts.scale + a.y,
                )
            })
            .collect();
        out.push(Detection {
            score,
            bbox: [xc - w / 2.0, yc - h / 2.0, xc + w / 2.0, yc + h / 2.0],
            keypoints,
        });
    }
    out
}

/// Weighted NMS: repeatedly take the best remaining detection, average (by score) every remaining
/// detection overlapping it by more than `iou_threshold` into it, keep its score. Best first; at most
/// `max` results (0: no limit).
pub fn weighted_nms(mut dets: Vec<Detection>, iou_threshold: f32, max: usize) -> Vec<Detection> {
    // Stable sort by descending score, as MediaPipe's std::sort over (index, score) pairs in practice
    // ties rarely; stability keeps the result deterministic.
    dets.sort_by(|a, b| b.score.total_cmp(&a.score));
    let mut remaining: Vec<Detection> = dets;
    let mut out = Vec::new();
    while let Some(top) = remaining.first().cloned() {
        let mut candidates = Vec::new();
        let mut rest = Vec::new();
        for d in remaining {
            if iou(top.bbox, d.bbox) > iou_threshold {
                candidates.push(d);
            } else {
                rest.push(d);
            }
        }
        let mut merged = top.clone();
        if !candidates.is_empty() {
            let total: f32 = candidates.iter().map(|c| c.score).sum();
            let mut bbox = [0.0f32; 4];
            let mut kps = vec![(0.0f32, 0.0f32); top.keypoints.len()];
            for c in &candidates {
                for (acc, v) in bbox.iter_mut().zip(c.bbox) {
                    *acc += v * c.score;
                }
                for (acc, v) in kps.iter_mut().zip(&c.keypoints) {
                    acc.0 += v.0 * c.score;
                    acc.1 += v.1 * c.score;
                }
            }
            merged.bbox = bbox.map(|v| v / total);
            merged.keypoints = kps.into_iter().map(|(x, y)| (x / total, y / total)).collect();
        }
        out.push(merged);
        remaining = rest;
        if max > 0 && out.len() >= max {
            break;
        }
    }
    out
}

impl Detection {
    /// Map from the letterboxed detector input back to image coordinates.
    pub fn remove_letterbox(&mut self, pad: &[f32; 4]) {
        let (x0, y0) = remove_letterbox(self.bbox[0], self.bbox[1], pad);
        let (x1, y1) = remove_letterbox(self.bbox[2], self.bbox[3], pad);
        self.bbox = [x0, y0, x1, y1];
        for k in &mut self.keypoints {
            *k = remove_letterbox(k.0, k.1, pad);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn det(score: f32, x: f32) -> Detection {
        Detection {
            score,
            bbox: [x, 0.0, x + 1.0, 1.0],
            keypoints: vec![(x, 0.5)],
        }
    }

    #[test]
    fn nms_averages_overlapping_detections_by_score() {
        let out = weighted_nms(vec![det(0.6, 0.2), det(0.9, 0.0), det(0.8, 5.0)], NMS_IOU, 0);
        assert_eq!(out.len(), 2);
        assert_eq!(out[0].score, 0.9);
        let expect = 0.2 * 0.6 / 1.5;
        assert!((out[0].bbox[0] - expect).abs() < 1e-6);
        assert!((out[0].keypoints[0].0 - expect).abs() < 1e-6);
        assert_eq!(out[1].bbox[0], 5.0);
        assert_eq!(
            weighted_nms(vec![det(0.6, 0.2), det(0.9, 0.0), det(0.8, 5.0)], NMS_IOU, 1).len(),
            1
        );
    }

    #[test]
    fn decode_applies_threshold_and_anchor_offsets() {
        let anchors = [Anchor { x: 0.5, y: 0.5 }, Anchor { x: 0.25, y: 0.25 }];
        let opts = DecodeOptions {
            num_coords: 6,
            num_keypoints: 1,
            scale: 100.0,
            score_clipping: 100.0,
            min_score: 0.5,
        };
        let boxes = [
            10.0, 0.0, 20.0, 20.0, 0.0, 10.0, /* second */ 0.0, 0.0, 10.0, 10.0, 0.0, 0.0,
        ];
        let d = decode(&boxes, &[3.0, -3.0], &anchors, &opts);
        assert_eq!(d.len(), 1);
        assert!((d[0].bbox[0] - 0.5).abs() < 1e-6 && (d[0].bbox[2] - 0.7).abs() < 1e-6);
        assert!((d[0].keypoints[0].1 - 0.6).abs() < 1e-6);
    }
}
