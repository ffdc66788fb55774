//! Where each value sits in a keypoint frame vector (MediaPipe Holistic / Hands semantics).

use serde::{Deserialize, Serialize};

/// Values per landmark: x, y (normalised image coordinates, 0..1 across the image) and z (relative depth).
pub const DIMS: usize = 3;
/// MediaPipe Pose landmarks.
pub const POSE_LANDMARKS: usize = 33;
/// MediaPipe Hand landmarks per hand.
pub const HAND_LANDMARKS: usize = 21;
/// Holistic frame length: pose | left hand | right hand.
pub const HOLISTIC_LEN: usize = (POSE_LANDMARKS + 2 * HAND_LANDMARKS) * DIMS; // 225
/// Hands frame length: left hand | right hand.
pub const HANDS_LEN: usize = 2 * HAND_LANDMARKS * DIMS; // 126

/// The two frame layouts of the authors' data.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Layout {
    /// 225 values: pose 33x3 | left hand 21x3 | right hand 21x3.
    Holistic,
    /// 126 values: left hand 21x3 | right hand 21x3.
    Hands,
}

/// A body part that MediaPipe detects (or fails to detect) as a whole.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Part {
    Pose,
    LeftHand,
    RightHand,
}

impl Part {
    pub const ALL: [Part; 3] = [Part::Pose, Part::LeftHand, Part::RightHand];

    pub fn landmarks(self) -> usize {
        match self {
            Part::Pose => POSE_LANDMARKS,
            Part::LeftHand | Part::RightHand => HAND_LANDMARKS,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Part::Pose => "pose",
            Part::LeftHand => "left_hand",
            Part::RightHand => "right_hand",
        }
    }
}

impl Layout {
    /// The layout with this many values per frame.
    pub fn from_len(len: usize) -> Option<Layout> {
        match len {
            HOLISTIC_LEN => Some(Layout::Holistic),
            HANDS_LEN => Some(Layout::Hands),
            _ => None,
        }
    }

    #[allow(clippy::len_without_is_empty)] // a layout is never empty; `len` is its frame length
    pub fn len(self) -> usize {
        match self {
            Layout::Holistic => HOLISTIC_LEN,
            Layout::Hands => HANDS_LEN,
        }
    }

    /// The parts this layout stores, in storage order.
    pub fn parts(self) -> &'static [Part] {
        match self {
            Layout::Holistic => &Part::ALL,
            Layout::Hands => &[Part::LeftHand, Part::RightHand],
        }
    }

    /// Value range of `part` in a frame of this layout, or `None` if the layout lacks it.
    pub fn range(self, part: Part) -> Option<std::ops::Range<usize>> {
        let hand = HAND_LANDMARKS * DIMS;
        let pose = POSE_LANDMARKS * DIMS;
        match (self, part) {
            (Layout::Holistic, Part::Pose) => Some(0..pose),
            (Layout::Holistic, Part::LeftHand) => Some(pose..pose + hand),
            (Layout::Holistic, Part::RightHand) => Some(pose + hand..pose + 2 * hand),
            (Layout::Hands, Part::Pose) => None,
            (Layout::Hands, Part::LeftHand) => Some(0..hand),
            (Layout::Hands, Part::RightHand) => Some(hand..2 * hand),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Layout::Holistic => "holistic",
            Layout::Hands => "hands",
        }
    }
}

/// MediaPipe Pose landmark indices (upper body and the ones the synthetic diver animates).
pub mod pose {
    pub const NOSE: usize = 0;
    pub const LEFT_EYE_INNER: usize = 1;
    pub const LEFT_EYE: usize = 2;
    pub const LEFT_EYE_OUTER: usize = 3;
    pub const RIGHT_EYE_INNER: usize = 4;
    pub const RIGHT_EYE: usize = 5;
    pub const RIGHT_EYE_OUTER: usize = 6;
    pub const LEFT_EAR: usize = 7;
    pub const RIGHT_EAR: usize = 8;
    pub const MOUTH_LEFT: usize = 9;
    pub const MOUTH_RIGHT: usize = 10;
    pub const LEFT_SHOULDER: usize = 11;
    pub const RIGHT_SHOULDER: usize = 12;
    pub const LEFT_ELBOW: usize = 13;
    pub const RIGHT_ELBOW: usize = 14;
    pub const LEFT_WRIST: usize = 15;
    pub const RIGHT_WRIST: usize = 16;
    pub const LEFT_PINKY: usize = 17;
    pub const RIGHT_PINKY: usize = 18;
    pub const LEFT_INDEX: usize = 19;
    pub const RIGHT_INDEX: usize = 20;
    pub const LEFT_THUMB: usize = 21;
    pub const RIGHT_THUMB: usize = 22;
    pub const LEFT_HIP: usize = 23;
    pub const RIGHT_HIP: usize = 24;
    pub const LEFT_KNEE: usize = 25;
    pub const RIGHT_KNEE: usize = 26;
    pub const LEFT_ANKLE: usize = 27;
    pub const RIGHT_ANKLE: usize = 28;
    pub const LEFT_HEEL: usize = 29;
    pub const RIGHT_HEEL: usize = 30;
    pub const LEFT_FOOT_INDEX: usize = 31;
    pub const RIGHT_FOOT_INDEX: usize = 32;
}

/// MediaPipe Hand landmark indices.
pub mod hand {
    pub const WRIST: usize = 0;
    pub const THUMB_CMC: usize = 1;
    pub const THUMB_MCP: usize = 2;
    pub const THUMB_IP: usize = 3;
    pub const THUMB_TIP: usize = 4;
    pub const INDEX_MCP: usize = 5;
    pub const INDEX_PIP: usize = 6;
    pub const INDEX_DIP: usize = 7;
    pub const INDEX_TIP: usize = 8;
    pub const MIDDLE_MCP: usize = 9;
    pub const MIDDLE_PIP: usize = 10;
    pub const MIDDLE_DIP: usize = 11;
    pub const MIDDLE_TIP: usize = 12;
    pub const RING_MCP: usize = 13;
    pub const RING_PIP: usize = 14;
    pub const RING_DIP: usize = 15;
    pub const RING_TIP: usize = 16;
    pub const PINKY_MCP: usize = 17;
    pub const PINKY_PIP: usize = 18;
    pub const PINKY_DIP: usize = 19;
    pub const PINKY_TIP: usize = 20;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_tile_the_frame() {
        for layout in [Layout::Holistic, Layout::Hands] {
            let mut next = 0;
            for part in layout.parts() {
                let r = layout.range(*part).unwrap();
                assert_eq!(r.start, next);
                assert_eq!(r.len(), part.landmarks() * DIMS);
                next = r.end;
            }
            assert_eq!(next, layout.len());
            assert_eq!(Layout::from_len(layout.len()), Some(layout));
        }
        assert_eq!(Layout::from_len(99), None);
    }
}
