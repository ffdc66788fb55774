//! An articulated 21-point hand (MediaPipe Hand landmark order) with per-finger flexion.
//!
//! The hand is posed by its wrist position and two unit vectors: `f`, from the wrist towards the middle
//! knuckle (the finger direction of a flat hand), and `n`, the palm normal (the way the palm faces).
//! The thumb side follows from the chirality: `n x f` in the canonical (mirrored-to-the-right) frame the
//! gestures are written in, so a left hand is simply the mirror image of a right hand.

use nalgebra::Vector3;

use crate::keypoints::layout::HAND_LANDMARKS;

pub type V3 = Vector3<f64>;

/// Finger flexion and thumb placement. Flexion runs from 0 (straight) to 1 (fully curled).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandShape {
    /// Index, middle, ring, pinky.
    pub flex: [f64; 4],
    /// Fan of the fingers, 0 (together) .. 1 (wide).
    pub spread: f64,
    /// Angle (radians) of the thumb away from the finger direction towards the thumb side.
    pub thumb_abduct: f64,
    /// Curl of the thumb across the palm, 0..1.
    pub thumb_flex: f64,
    /// Thumb tip pulled onto the index tip (0..1): the OKAY ring.
    pub pinch: f64,
}

impl HandShape {
    /// A loose, half-open hand: what a diver's hand does when it is not signalling.
    pub const RELAXED: HandShape = HandShape {
        flex: [0.35, 0.42, 0.48, 0.55],
        spread: 0.25,
        thumb_abduct: 0.55,
        thumb_flex: 0.3,
        pinch: 0.0,
    };
    /// Flat hand, fingers together (STOP, LEVEL, sweeps).
    pub const FLAT: HandShape = HandShape {
        flex: [0.03, 0.03, 0.04, 0.05],
        spread: 0.08,
        thumb_abduct: 0.3,
        thumb_flex: 0.1,
        pinch: 0.0,
    };
    /// Fist with the thumb out (ASCEND, DESCEND).
    pub const THUMB_OUT: HandShape = HandShape {
        flex: [0.95, 0.97, 0.97, 0.95],
        spread: 0.0,
        thumb_abduct: 1.35,
        thumb_flex: 0.0,
        pinch: 0.0,
    };
    /// Index finger pointing, the other fingers curled, thumb over them (ME, YOU, FOLLOW_ME, BUDDY_UP).
    pub const POINT: HandShape = HandShape {
        flex: [0.02, 0.92, 0.95, 0.95],
        spread: 0.05,
        thumb_abduct: 0.45,
        thumb_flex: 0.85,
        pinch: 0.0,
    };
    /// Thumb and index tips touching in a ring, other fingers open (OKAY).
    pub const RING: HandShape = HandShape {
        flex: [0.5, 0.12, 0.16, 0.22],
        spread: 0.35,
        thumb_abduct: 0.7,
        thumb_flex: 0.35,
        pinch: 1.0,
    };

    /// Fist, thumb folded over the fingers (STOP's "hold", the "low on air" fist, gripping gear).
    pub const FIST: HandShape = HandShape {
        flex: [0.95, 0.97, 0.97, 0.95],
        spread: 0.0,
        thumb_abduct: 0.35,
        thumb_flex: 0.85,
        pinch: 0.0,
    };
    /// All four fingers curled onto the thumb in a closed "O" (OKAY with gloves).
    pub const CLOSED_O: HandShape = HandShape {
        flex: [0.52, 0.56, 0.6, 0.64],
        spread: 0.05,
        thumb_abduct: 0.75,
        thumb_flex: 0.35,
        pinch: 1.0,
    };
    /// Fingertips bunched together, slightly curled (touching the chest for ME).
    pub const FINGERTIPS: HandShape = HandShape {
        flex: [0.38, 0.4, 0.42, 0.45],
        spread: 0.0,
        thumb_abduct: 0.5,
        thumb_flex: 0.55,
        pinch: 0.0,
    };
    /// Fingers curled in towards the palm: the closing half of a beckoning wave.
    pub const CURLED: HandShape = HandShape {
        flex: [0.8, 0.85, 0.85, 0.82],
        spread: 0.1,
        thumb_abduct: 0.5,
        thumb_flex: 0.3,
        pinch: 0.0,
    };
    /// Thumb and index pinched, the other fingers curled (holding the nose to equalise).
    pub const PINCH: HandShape = HandShape {
        flex: [0.55, 0.8, 0.85, 0.9],
        spread: 0.05,
        thumb_abduct: 0.7,
        thumb_flex: 0.35,
        pinch: 1.0,
    };

    /// Linear blend towards `other` (`w` = 0 gives `self`).
    pub fn lerp(&self, other: &HandShape, w: f64) -> HandShape {
        let l = |a: f64, b: f64| a + (b - a) * w;
        HandShape {
            flex: std::array::from_fn(|i| l(self.flex[i], other.flex[i])),
            spread: l(self.spread, other.spread),
            thumb_abduct: l(self.thumb_abduct, other.thumb_abduct),
            thumb_flex: l(self.thumb_flex, other.thumb_flex),
            pinch: l(self.pinch, other.pinch),
        }
    }

    /// The shape with every flexion moved by `d` (clamped to 0..1): per-clip sloppiness.
    pub fn perturbed(&self, d: [f64; 5]) -> HandShape {
        let c = |v: f64| v.clamp(0.0, 1.0);
        HandShape {
            flex: std::array::from_fn(|i| c(self.flex[i] + d[i])),
            thumb_flex: c(self.thumb_flex + d[4]),
            ..*self
        }
    }
}

/// Wrist placement and orientation of a hand, in the frame the caller works in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandPose {
    pub wrist: V3,
    /// Unit vector wrist -> middle knuckle.
    pub f: V3,
    /// Unit palm normal, orthogonal to `f`.
    pub n: V3,
}

/// Knuckle offsets (along f, towards the thumb) and phalanx lengths (m) of a 19 cm hand.
const KNUCKLES: [(f64, f64); 4] = [(0.092, 0.027), (0.090, 0.006), (0.084, -0.014), (0.076, -0.032)];
const PHALANGES: [[f64; 3]; 4] = [
    [0.042, 0.025, 0.021],
    [0.047, 0.029, 0.022],
    [0.044, 0.027, 0.022],
    [0.034, 0.020, 0.019],
];
/// Fan angle per finger at full spread (radians, positive towards the thumb).
const FAN: [f64; 4] = [0.2, 0.05, -0.1, -0.24];
/// Joint angles (MCP, PIP, DIP) at full flexion.
const CURL: [f64; 3] = [1.45, 1.75, 1.15];
const THUMB: [f64; 3] = [0.046, 0.032, 0.027];

/// Rotate unit `d` towards direction `b` by `angle` (in the plane they span).
fn rotate_towards(d: V3, b: V3, angle: f64) -> V3 {
    let perp = b - d * b.dot(&d);
    let norm = perp.norm();
    if norm < 1e-9 {
        return d;
    }
    d * angle.cos() + perp / norm * angle.sin()
}

/// The 21 landmarks of a hand of length `scale * 19 cm` in MediaPipe order, in the canonical
/// (thumb = n x f) chirality. Mirror the result for the other hand.
pub fn landmarks(pose: &HandPose, shape: &HandShape, scale: f64) -> [V3; HAND_LANDMARKS] {
    let (f, n) = (pose.f, pose.n);
    let t = n.cross(&f);
    let w = pose.wrist;
    let mut out = [w; HAND_LANDMARKS];

    for finger in 0..4 {
        let (along, side) = KNUCKLES[finger];
        let mcp = w + (f * along + t * side) * scale;
        let fan = FAN[finger] * (0.3 + shape.spread);
        let d = f * fan.cos() + t * fan.sin();
        let base = 5 + finger * 4;
        out[base] = mcp;
        let mut p = mcp;
        let mut bend = 0.0;
        for joint in 0..3 {
            bend += CURL[joint] * shape.flex[finger];
            // Curling turns the finger about the knuckle axis towards the palm side.
            let dir = d * bend.cos() + n * bend.sin();
            p += dir * PHALANGES[finger][joint] * scale;
            out[base + 1 + joint] = p;
        }
    }

    // Thumb: base on the palm's thumb side, pointing between the fingers and the thumb side, curling
    // across the palm towards the little finger.
    let cmc = w + (f * 0.024 + t * 0.021 + n * 0.008) * scale;
    out[1] = cmc;
    let a = shape.thumb_abduct;
    let mut d = (f * a.cos() + t * a.sin() + n * (0.25 + 0.3 * shape.thumb_flex)).normalize();
    let across = (n * 0.7 - t * 0.7).normalize();
    let mut p = cmc;
    let angles = [0.35, 0.6, 0.5];
    for (joint, len) in THUMB.iter().enumerate() {
        d = rotate_towards(d, across, angles[joint] * shape.thumb_flex);
        p += d * *len * scale;
        out[2 + joint] = p;
    }
    if shape.pinch > 0.0 {
        // Close the ring: the tip meets the index tip, the IP joint bows out between.
        let target = out[8] + n * 0.006 * scale;
        let tip = out[4] + (target - out[4]) * shape.pinch;
        let bow = (out[2] + tip) * 0.5 + (n * 0.012 + t * 0.012) * scale;
        out[3] = out[3] + (bow - out[3]) * shape.pinch;
        out[4] = tip;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::keypoints::layout::hand;

    fn pose() -> HandPose {
        HandPose {
            wrist: V3::zeros(),
            f: V3::new(0.0, -1.0, 0.0),
            n: V3::new(0.0, 0.0, -1.0),
        }
    }

    #[test]
    fn flat_hand_is_about_nineteen_centimetres() {
        let p = landmarks(&pose(), &HandShape::FLAT, 1.0);
        let len = (p[hand::MIDDLE_TIP] - p[hand::WRIST]).norm();
        assert!((0.17..0.21).contains(&len), "hand length {len}");
    }

    #[test]
    fn fist_brings_tips_back_towards_the_palm() {
        let open = landmarks(&pose(), &HandShape::FLAT, 1.0);
        let fist = landmarks(&pose(), &HandShape::THUMB_OUT, 1.0);
        let reach = |p: &[V3; 21]| (p[hand::MIDDLE_TIP] - p[hand::WRIST]).norm();
        assert!(reach(&fist) < 0.6 * reach(&open));
        // The extended thumb sticks out to the thumb side (n x f = -x here).
        assert!(
            fist[hand::THUMB_TIP].x < -0.05,
            "thumb tip {:?}",
            fist[hand::THUMB_TIP]
        );
    }

    #[test]
    fn ring_closes_thumb_on_index() {
        let p = landmarks(&pose(), &HandShape::RING, 1.0);
        assert!((p[hand::THUMB_TIP] - p[hand::INDEX_TIP]).norm() < 0.012);
    }
}
