//! Which hand is which: a hand detector names each hand it finds left or right, and gets it wrong for a
//! few frames at a time (a hand turned edge-on, the two hands close together, a hand crossing the
//! body). The pose model places both wrists every frame, so where both are known the pose settles the
//! question: a hand belongs to the side whose pose wrist it is at.
//!
//! [`hands_by_pose`] gives a hand to the other side only on clear evidence (its wrist much nearer the
//! other pose wrist than its own, and far from its own), so hands held together (BUDDY_UP), crossed
//! arms and the pose's jitter leave the detector's names as they are.

use crate::frame::Frame;
use crate::layout::{DIMS, Part, hand, pose};

/// A hand goes to the other side when its wrist is nearer the other pose wrist than this share of its
/// distance to its own.
pub const NEARER: f32 = 0.5;
/// ... and at least this many shoulder widths from its own pose wrist (the pose's wrists jitter; a
/// misnamed hand is usually a forearm or more away).
pub const AWAY: f32 = 0.35;

fn xy(v: &[f32], i: usize) -> [f32; 2] {
    [v[i * DIMS], v[i * DIMS + 1]]
}

fn dist(a: [f32; 2], b: [f32; 2]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// The frame with its hands given to the sides the pose puts them on, or `None` when the detector's
/// names stand (no pose, no hand, or no clear evidence against them). Image coordinates, x and y only:
/// a hand's depth is relative to its own wrist.
pub fn hands_by_pose(frame: &Frame) -> Option<Frame> {
    let p = frame.part(Part::Pose)?;
    let wrists = [xy(p, pose::LEFT_WRIST), xy(p, pose::RIGHT_WRIST)];
    let width = dist(xy(p, pose::LEFT_SHOULDER), xy(p, pose::RIGHT_SHOULDER));
    if !(width.is_finite() && width > 1e-4) {
        return None;
    }
    let hands =
        [frame.part(Part::LeftHand), frame.part(Part::RightHand)].map(|h| h.map(|v| xy(v, hand::WRIST)));
    let swap = match hands {
        [Some(l), Some(r)] => {
            let keep = dist(l, wrists[0]) + dist(r, wrists[1]);
            let swapped = dist(l, wrists[1]) + dist(r, wrists[0]);
            swapped < NEARER * keep && keep > 2.0 * AWAY * width
        }
        [Some(h), None] | [None, Some(h)] => {
            let own = usize::from(hands[0].is_none());
            let (d_own, d_other) = (dist(h, wrists[own]), dist(h, wrists[1 - own]));
            d_other < NEARER * d_own && d_own > AWAY * width
        }
        [None, None] => false,
    };
    // A non-finite coordinate fails every comparison above: the names stand.
    swap.then(|| {
        let mut out = frame.clone();
        out.swap_hands();
        out
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layout::Layout;

    /// A diver square on: shoulders at x 0.4 / 0.6 (her left on the image's right, as MediaPipe names
    /// them), wrists below them, each hand (a few landmarks) at `hands` = (left, right) wrist positions.
    fn frame(hands: [Option<[f32; 2]>; 2]) -> Frame {
        let mut f = Frame::empty(Layout::Holistic);
        let mut p = vec![0.0f32; 33 * DIMS];
        let mut put = |i: usize, x: f32, y: f32| {
            p[i * DIMS] = x;
            p[i * DIMS + 1] = y;
        };
        put(pose::LEFT_SHOULDER, 0.6, 0.4);
        put(pose::RIGHT_SHOULDER, 0.4, 0.4);
        put(pose::LEFT_WRIST, 0.65, 0.3);
        put(pose::RIGHT_WRIST, 0.35, 0.6);
        f.set_part(Part::Pose, &p);
        for (part, at) in [Part::LeftHand, Part::RightHand].into_iter().zip(hands) {
            if let Some([x, y]) = at {
                let v: Vec<f32> = (0..21).flat_map(|i| [x, y - 0.005 * i as f32, 0.0]).collect();
                f.set_part(part, &v);
            }
        }
        f
    }

    const AT_LEFT: [f32; 2] = [0.652, 0.302];
    const AT_RIGHT: [f32; 2] = [0.348, 0.598];

    #[test]
    fn hands_at_their_own_wrists_keep_their_names() {
        assert!(hands_by_pose(&frame([Some(AT_LEFT), Some(AT_RIGHT)])).is_none());
        assert!(hands_by_pose(&frame([Some(AT_LEFT), None])).is_none());
        assert!(hands_by_pose(&frame([None, Some(AT_RIGHT)])).is_none());
        assert!(hands_by_pose(&frame([None, None])).is_none());
    }

    #[test]
    fn misnamed_hands_go_to_the_side_the_pose_puts_them_on() {
        let f = frame([Some(AT_RIGHT), Some(AT_LEFT)]);
        let fixed = hands_by_pose(&f).expect("a swapped pair is put right");
        assert_eq!(fixed.landmark(Part::LeftHand, 0), f.landmark(Part::RightHand, 0));
        assert_eq!(fixed.landmark(Part::RightHand, 0), f.landmark(Part::LeftHand, 0));
        assert_eq!(fixed.part(Part::Pose), f.part(Part::Pose));
        // One hand, named for the wrong side: it moves, and the side it left is missing.
        let one = hands_by_pose(&frame([Some(AT_RIGHT), None])).expect("a lone misnamed hand moves");
        assert!(!one.is_present(Part::LeftHand));
        assert_eq!(
            one.landmark(Part::RightHand, 0).map(|p| [p[0], p[1]]),
            Some(AT_RIGHT)
        );
    }

    #[test]
    fn hands_together_or_without_a_pose_are_left_alone() {
        // BUDDY_UP: both hands side by side in front of the chest, about as far from either pose wrist:
        // no evidence either way.
        let mid = [Some([0.49, 0.45]), Some([0.51, 0.45])];
        assert!(hands_by_pose(&frame(mid)).is_none());
        let mut no_pose = frame([Some(AT_RIGHT), Some(AT_LEFT)]);
        no_pose.clear_part(Part::Pose);
        assert!(hands_by_pose(&no_pose).is_none());
        // A hand a little off its own wrist but not near the other stays.
        assert!(hands_by_pose(&frame([Some([0.55, 0.4]), None])).is_none());
    }
}
