//! One frame of keypoints, with the presence of each part made explicit.

use serde::{Deserialize, Serialize};

use super::layout::{DIMS, Layout, Part, pose};

/// MediaPipe pose landmarks that trade places in a mirror image (left and right of the body).
const POSE_PAIRS: [(usize, usize); 16] = [
    (pose::LEFT_EYE_INNER, pose::RIGHT_EYE_INNER),
    (pose::LEFT_EYE, pose::RIGHT_EYE),
    (pose::LEFT_EYE_OUTER, pose::RIGHT_EYE_OUTER),
    (pose::LEFT_EAR, pose::RIGHT_EAR),
    (pose::MOUTH_LEFT, pose::MOUTH_RIGHT),
    (pose::LEFT_SHOULDER, pose::RIGHT_SHOULDER),
    (pose::LEFT_ELBOW, pose::RIGHT_ELBOW),
    (pose::LEFT_WRIST, pose::RIGHT_WRIST),
    (pose::LEFT_PINKY, pose::RIGHT_PINKY),
    (pose::LEFT_INDEX, pose::RIGHT_INDEX),
    (pose::LEFT_THUMB, pose::RIGHT_THUMB),
    (pose::LEFT_HIP, pose::RIGHT_HIP),
    (pose::LEFT_KNEE, pose::RIGHT_KNEE),
    (pose::LEFT_ANKLE, pose::RIGHT_ANKLE),
    (pose::LEFT_HEEL, pose::RIGHT_HEEL),
    (pose::LEFT_FOOT_INDEX, pose::RIGHT_FOOT_INDEX),
];

/// Why a raw vector is not a usable frame.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FrameError {
    #[error("expected 225 (holistic) or 126 (hands) values per frame, found {0}")]
    Length(usize),
    #[error("expected {expected} values per frame ({layout} layout), found {found}")]
    LayoutMismatch {
        layout: &'static str,
        expected: usize,
        found: usize,
    },
    #[error("{part} has {nan} NaN values out of {total}; a part must be all NaN (missing) or finite")]
    PartlyNan {
        part: &'static str,
        nan: usize,
        total: usize,
    },
    #[error("value {index} is infinite ({value})")]
    Infinite { index: usize, value: f64 },
}

/// A keypoint frame: the raw layout vector plus which parts were detected.
///
/// Missing parts are stored as zeros (the authors' convention) and flagged absent, so that code reading
/// `values` sees what the models were trained on while code asking `is_present` never mistakes the zeros
/// for a detection.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    layout: Layout,
    values: Vec<f32>,
    present: [bool; 3],
}

fn part_slot(part: Part) -> usize {
    match part {
        Part::Pose => 0,
        Part::LeftHand => 1,
        Part::RightHand => 2,
    }
}

impl Frame {
    /// A frame with every part missing.
    pub fn empty(layout: Layout) -> Frame {
        Frame {
            layout,
            values: vec![0.0; layout.len()],
            present: [false; 3],
        }
    }

    /// Build a frame from a raw vector in either layout; the layout follows from the length.
    ///
    /// A part that is all zeros or all NaN is missing. A part with some NaN values, or any infinite
    /// value, is an error: it is neither a detection nor the missing-part convention.
    pub fn from_values(raw: &[f64]) -> Result<Frame, FrameError> {
        let layout = Layout::from_len(raw.len()).ok_or(FrameError::Length(raw.len()))?;
        Self::from_values_in(layout, raw)
    }

    /// Like [`Frame::from_values`] but insisting on one layout.
    pub fn from_values_in(layout: Layout, raw: &[f64]) -> Result<Frame, FrameError> {
        if raw.len() != layout.len() {
            return Err(FrameError::LayoutMismatch {
                layout: layout.name(),
                expected: layout.len(),
                found: raw.len(),
            });
        }
        if let Some((index, &value)) = raw.iter().enumerate().find(|(_, v)| v.is_infinite()) {
            return Err(FrameError::Infinite { index, value });
        }
        let mut frame = Frame::empty(layout);
        for &part in layout.parts() {
            let range = layout.range(part).expect("part of its own layout");
            let slice = &raw[range.clone()];
            let nan = slice.iter().filter(|v| v.is_nan()).count();
            if nan == slice.len() {
                continue;
            }
            if nan > 0 {
                return Err(FrameError::PartlyNan {
                    part: part.name(),
                    nan,
                    total: slice.len(),
                });
            }
            if slice.iter().all(|v| *v == 0.0) {
                continue;
            }
            for (dst, src) in frame.values[range].iter_mut().zip(slice) {
                *dst = *src as f32;
            }
            frame.present[part_slot(part)] = true;
        }
        Ok(frame)
    }

    /// Build from f32 values (e.g. a live extractor). Same rules as [`Frame::from_values`].
    pub fn from_f32(raw: &[f32]) -> Result<Frame, FrameError> {
        let wide: Vec<f64> = raw.iter().map(|v| *v as f64).collect();
        Self::from_values(&wide)
    }

    pub fn layout(&self) -> Layout {
        self.layout
    }

    /// The layout vector, missing parts as zeros.
    pub fn values(&self) -> &[f32] {
        &self.values
    }

    pub fn is_present(&self, part: Part) -> bool {
        self.layout.range(part).is_some() && self.present[part_slot(part)]
    }

    /// True when no part of the frame was detected.
    pub fn is_empty(&self) -> bool {
        self.layout.parts().iter().all(|p| !self.is_present(*p))
    }

    /// The values of one part, if the layout has it and it was detected.
    pub fn part(&self, part: Part) -> Option<&[f32]> {
        if !self.is_present(part) {
            return None;
        }
        self.layout.range(part).map(|r| &self.values[r])
    }

    /// Overwrite one part with landmark values (length `landmarks * 3`), marking it present.
    pub fn set_part(&mut self, part: Part, values: &[f32]) {
        let range = self.layout.range(part).expect("layout has this part");
        assert_eq!(values.len(), range.len(), "part value count");
        self.values[range].copy_from_slice(values);
        self.present[part_slot(part)] = true;
    }

    /// Mark one part missing (zeros, absent).
    pub fn clear_part(&mut self, part: Part) {
        if let Some(range) = self.layout.range(part) {
            self.values[range].fill(0.0);
            self.present[part_slot(part)] = false;
        }
    }

    /// The frame as a mirror would show it: x -> 1 - x, the body's left and right landmarks exchanged and
    /// the two hand slots exchanged (MediaPipe names a hand by the body side it belongs to).
    pub fn mirrored(&self) -> Frame {
        let mut out = Frame::empty(self.layout);
        self.mirror_into(&mut out);
        out
    }

    /// [`Frame::mirrored`] written into `out`, which takes this frame's layout (no allocation when it
    /// has it already).
    pub fn mirror_into(&self, out: &mut Frame) {
        if out.layout != self.layout {
            *out = Frame::empty(self.layout);
        }
        out.values.copy_from_slice(&self.values);
        out.present = self.present;
        for x in out.values.chunks_exact_mut(DIMS) {
            x[0] = 1.0 - x[0];
        }
        if let Some(r) = self.layout.range(Part::Pose) {
            let v = &mut out.values[r];
            for (a, b) in POSE_PAIRS {
                for k in 0..DIMS {
                    v.swap(a * DIMS + k, b * DIMS + k);
                }
            }
        }
        out.swap_hands();
        // Missing parts stay the authors' zeros, not 1 - 0.
        for part in Part::ALL {
            if !out.is_present(part)
                && let Some(r) = out.layout.range(part)
            {
                out.values[r].fill(0.0);
            }
        }
    }

    /// The Hands layout of this frame (drops the pose).
    pub fn to_hands(&self) -> Frame {
        if self.layout == Layout::Hands {
            return self.clone();
        }
        let mut out = Frame::empty(Layout::Hands);
        for part in [Part::LeftHand, Part::RightHand] {
            if let Some(v) = self.part(part) {
                out.set_part(part, v);
            }
        }
        out
    }

    /// Exchange the two hand slots, values and presence (nothing in a layout without both).
    pub fn swap_hands(&mut self) {
        if let (Some(l), Some(r)) = (
            self.layout.range(Part::LeftHand),
            self.layout.range(Part::RightHand),
        ) {
            let (lo, hi) = self.values.split_at_mut(r.start);
            lo[l].swap_with_slice(&mut hi[..r.len()]);
            self.present
                .swap(part_slot(Part::LeftHand), part_slot(Part::RightHand));
        }
    }

    /// Landmark `i` of `part` as (x, y, z), if present.
    pub fn landmark(&self, part: Part, i: usize) -> Option<[f32; 3]> {
        let v = self.part(part)?;
        let at = i * DIMS;
        (at + 2 < v.len()).then(|| [v[at], v[at + 1], v[at + 2]])
    }

    /// The diver's bounding box in normalised image coordinates from every present landmark.
    pub fn bbox(&self) -> Option<BBox> {
        let mut b: Option<BBox> = None;
        for &part in self.layout.parts() {
            let Some(v) = self.part(part) else { continue };
            for p in v.chunks_exact(DIMS) {
                let (x, y) = (p[0], p[1]);
                b = Some(match b {
                    None => BBox {
                        x_min: x,
                        y_min: y,
                        x_max: x,
                        y_max: y,
                    },
                    Some(b) => BBox {
                        x_min: b.x_min.min(x),
                        y_min: b.y_min.min(y),
                        x_max: b.x_max.max(x),
                        y_max: b.y_max.max(y),
                    },
                });
            }
        }
        b
    }
}

/// An axis-aligned box in normalised image coordinates (0..1; y down).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BBox {
    pub x_min: f32,
    pub y_min: f32,
    pub x_max: f32,
    pub y_max: f32,
}

impl BBox {
    pub fn center(&self) -> (f32, f32) {
        ((self.x_min + self.x_max) / 2.0, (self.y_min + self.y_max) / 2.0)
    }
    pub fn width(&self) -> f32 {
        self.x_max - self.x_min
    }
    pub fn height(&self) -> f32 {
        self.y_max - self.y_min
    }
    /// Area as a fraction of the image.
    pub fn area(&self) -> f32 {
        self.width().max(0.0) * self.height().max(0.0)
    }
}

/// Share of frames in which each part was detected.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Coverage {
    pub pose: f64,
    pub left_hand: f64,
    pub right_hand: f64,
}

impl Coverage {
    /// Coverage over a run of frames (all zeros for no frames).
    pub fn of<'a>(frames: impl IntoIterator<Item = &'a Frame>) -> Coverage {
        let (mut n, mut c) = (0usize, [0usize; 3]);
        for f in frames {
            n += 1;
            for (slot, part) in Part::ALL.iter().enumerate() {
                c[slot] += f.is_present(*part) as usize;
            }
        }
        if n == 0 {
            return Coverage::default();
        }
        let r = |k: usize| c[k] as f64 / n as f64;
        Coverage {
            pose: r(0),
            left_hand: r(1),
            right_hand: r(2),
        }
    }

    /// Mean of the two hands' coverage: a one-number summary of how often hands were seen. (The share of
    /// frames with at least one hand cannot be derived from the per-part shares.)
    pub fn hands(&self) -> f64 {
        (self.left_hand + self.right_hand) / 2.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layout::{HANDS_LEN, HOLISTIC_LEN};

    #[test]
    fn a_mirror_image_exchanges_sides_keeps_missing_parts_missing_and_undoes_itself() {
        let mut f = Frame::empty(Layout::Holistic);
        let mut pose = vec![0.0f32; 99];
        for (i, v) in pose.iter_mut().enumerate() {
            *v = 0.001 * i as f32;
        }
        f.set_part(Part::Pose, &pose);
        f.set_part(Part::LeftHand, &[0.25; 63]);
        let m = f.mirrored();
        // The left hand is now the right one, at 1 - x; the left slot is missing, and all zeros.
        assert!(!m.is_present(Part::LeftHand));
        assert!(m.values()[99..162].iter().all(|v| *v == 0.0));
        let r = m.part(Part::RightHand).unwrap();
        assert_eq!((r[0], r[1], r[2]), (0.75, 0.25, 0.25));
        // Left and right shoulders (11, 12) trade places, x mirrored.
        let (l, rs) = (
            f.landmark(Part::Pose, 11).unwrap(),
            m.landmark(Part::Pose, 12).unwrap(),
        );
        assert!((rs[0] - (1.0 - l[0])).abs() < 1e-6 && rs[1] == l[1] && rs[2] == l[2]);
        // Twice is the frame itself, into a buffer of another layout too.
        let mut out = Frame::empty(Layout::Hands);
        m.mirror_into(&mut out);
        assert_eq!(out.layout(), Layout::Holistic);
        assert_eq!(out.is_present(Part::LeftHand), f.is_present(Part::LeftHand));
        for (a, b) in out.values().iter().zip(f.values()) {
            assert!((a - b).abs() < 1e-6);
        }
    }

    fn holistic_with(pose: f64, left: f64, right: f64) -> Vec<f64> {
        let mut v = vec![pose; 99];
        v.extend(std::iter::repeat_n(left, 63));
        v.extend(std::iter::repeat_n(right, 63));
        v
    }

    #[test]
    fn zeros_and_nan_mean_missing() {
        let f = Frame::from_values(&holistic_with(0.5, 0.0, f64::NAN)).unwrap();
        assert!(f.is_present(Part::Pose));
        assert!(!f.is_present(Part::LeftHand));
        assert!(!f.is_present(Part::RightHand));
        assert!(f.values()[99..].iter().all(|v| *v == 0.0));
    }

    #[test]
    fn partly_nan_and_inf_are_errors() {
        let mut v = holistic_with(0.5, 0.5, 0.5);
        v[100] = f64::NAN;
        assert!(matches!(
            Frame::from_values(&v),
            Err(FrameError::PartlyNan {
                part: "left_hand",
                ..
            })
        ));
        v[100] = f64::INFINITY;
        assert!(matches!(
            Frame::from_values(&v),
            Err(FrameError::Infinite { index: 100, .. })
        ));
        assert_eq!(Frame::from_values(&[0.0; 10]), Err(FrameError::Length(10)));
    }

    #[test]
    fn hands_conversion_keeps_hands() {
        let f = Frame::from_values(&holistic_with(0.1, 0.2, 0.0)).unwrap();
        let h = f.to_hands();
        assert_eq!(h.values().len(), HANDS_LEN);
        assert!(h.is_present(Part::LeftHand) && !h.is_present(Part::RightHand) && !h.is_present(Part::Pose));
        assert!(h.values()[..63].iter().all(|v| (*v - 0.2).abs() < 1e-6));
        assert_eq!(f.values().len(), HOLISTIC_LEN);
    }

    #[test]
    fn bbox_and_coverage() {
        let mut f = Frame::empty(Layout::Holistic);
        assert!(f.bbox().is_none());
        let mut hand = vec![0.0f32; 63];
        hand[0] = 0.2;
        hand[1] = 0.3;
        hand[3] = 0.6;
        hand[4] = 0.9;
        for p in hand[6..].chunks_exact_mut(3) {
            p[0] = 0.4;
            p[1] = 0.5;
        }
        f.set_part(Part::RightHand, &hand);
        let b = f.bbox().unwrap();
        assert_eq!((b.x_min, b.y_min, b.x_max, b.y_max), (0.2, 0.3, 0.6, 0.9));
        let frames = [f.clone(), Frame::empty(Layout::Holistic)];
        let c = Coverage::of(&frames);
        assert_eq!((c.pose, c.left_hand, c.right_hand), (0.0, 0.0, 0.5));
    }
}
