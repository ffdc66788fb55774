//! The diver as the mission sees her ([`DiverBox`]): where she is in the image, from everything detected
//! of her, and how far away, from body proportions that are actually in view.
//!
//! The box of every present landmark locates the diver well but measures her badly: it spans whatever was
//! detected, so with only the hands in view it is a fraction of her and would put her far away while she
//! is within reach; with arms raised in a sign it doubles. Distance comes instead from the pose's shoulder
//! width and torso length, which only the pose provides: a frame without the pose has no distance cue, and
//! the mission then does not close in on the diver.
//!
//! Units: the mission's sizes are `sqrt(w·h)` of a box in normalised image coordinates, i.e. lengths in
//! units of `sqrt(image width · image height)`. A body length is turned into "the size of the reference
//! diver ([`REFERENCE_SIZE_M`]) at the same distance", so a scale of 0.30 is 2.0 m and 0.40 is 1.5 m
//! where one unit of that image scale is one metre at one metre (a focal length of 0.75 image widths,
//! about 67 degrees across at 16:9: the BlueROV2 camera behind its flat port under water).

use diverlink_fsm::DiverBox;

use super::frame::Frame;
use super::layout::{Part, pose};
use super::normalise::ASPECT;

/// The size of the diver the mission's box sizes are stated for (docs/mission.md): its default follow
/// target 0.30 is this diver at 2 m.
pub const REFERENCE_SIZE_M: f64 = 0.6;
/// Average distance between MediaPipe's shoulder landmarks on an adult diver (m; the synthetic divers'
/// mean, within the adult range of about 0.33 to 0.43).
pub const SHOULDER_WIDTH_M: f64 = 0.38;
/// Average distance from the shoulder midpoint to the hip midpoint (m; the synthetic divers' mean).
pub const TORSO_LENGTH_M: f64 = 0.50;

/// Body lengths below this (image widths) are degenerate detections, not a diver far away.
const MIN_SPAN: f64 = 1e-3;

impl Frame {
    /// The diver in this frame for the mission: the box of every present landmark (clipped to the image)
    /// and the distance cue [`Frame::body_scale`]; `None` when nothing was detected in the image.
    pub fn diver_view(&self) -> Option<DiverBox> {
        let b = self.bbox()?;
        let view = DiverBox::from_corners(b.x_min.into(), b.y_min.into(), b.x_max.into(), b.y_max.into())?;
        Some(view.with_scale(self.body_scale()))
    }

    /// The diver's apparent size in the mission's box-size units (see the module documentation), from
    /// her shoulder width and torso length; `None` without the pose, or when neither the two shoulders nor
    /// the shoulders and hips lie inside the image (MediaPipe places landmarks it cannot see by guesswork).
    ///
    /// Turning away foreshortens the shoulders and leaning towards the camera the torso; neither makes a
    /// length longer, so the larger of the two estimates is the nearer to the truth, and the error that
    /// remains puts the diver farther from the vehicle's stand-off, not closer. A diver smaller than
    /// average reads as farther than she is, by the ratio of her shoulders to [`SHOULDER_WIDTH_M`].
    pub fn body_scale(&self) -> Option<f64> {
        let at = |l: usize| {
            let p = self.landmark(Part::Pose, l)?;
            let (x, y) = (f64::from(p[0]), f64::from(p[1]));
            // Lengths in image widths: y is a share of the height.
            ((0.0..=1.0).contains(&x) && (0.0..=1.0).contains(&y)).then_some([x, y * f64::from(ASPECT)])
        };
        let span =
            |a: [f64; 2], b: [f64; 2]| Some((a[0] - b[0]).hypot(a[1] - b[1])).filter(|d| *d >= MIN_SPAN);
        let mid = |a: [f64; 2], b: [f64; 2]| [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0];
        let shoulders = at(pose::LEFT_SHOULDER).zip(at(pose::RIGHT_SHOULDER));
        let hips = at(pose::LEFT_HIP).zip(at(pose::RIGHT_HIP));
        // Each cue as image widths per metre of body.
        let by_shoulders = shoulders
            .and_then(|(l, r)| span(l, r))
            .map(|d| d / SHOULDER_WIDTH_M);
        let by_torso = shoulders
            .zip(hips)
            .and_then(|((ls, rs), (lh, rh))| span(mid(ls, rs), mid(lh, rh)))
            .map(|d| d / TORSO_LENGTH_M);
        let per_m = match (by_shoulders, by_torso) {
            (Some(a), Some(b)) => a.max(b),
            (a, b) => a.or(b)?,
        };
        // Image widths -> sqrt(width · height) units.
        Some(per_m * REFERENCE_SIZE_M / f64::from(ASPECT).sqrt())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Layout;
    use crate::layout::{DIMS, HAND_LANDMARKS, POSE_LANDMARKS};

    /// A hand: 21 landmarks spread over `size` image widths around (x, y).
    fn hand(x: f32, y: f32, size: f32) -> Vec<f32> {
        (0..HAND_LANDMARKS)
            .flat_map(|i| {
                let k = i as f32 / (HAND_LANDMARKS - 1) as f32 - 0.5;
                [x + k * size, y + k * size, 0.0]
            })
            .collect()
    }

    /// A pose with the shoulders `width` image widths apart and the hips `torso` image widths below them,
    /// centred on (x, y); every other landmark on the shoulder midpoint.
    fn pose_at(x: f32, y: f32, width: f32, torso: f32) -> Vec<f32> {
        let mut v = vec![0.0; POSE_LANDMARKS * DIMS];
        let mut set = |l: usize, px: f32, py: f32| {
            v[l * DIMS] = px;
            v[l * DIMS + 1] = py;
        };
        for l in 0..POSE_LANDMARKS {
            set(l, x, y);
        }
        let down = torso / ASPECT;
        set(pose::LEFT_SHOULDER, x + width / 2.0, y);
        set(pose::RIGHT_SHOULDER, x - width / 2.0, y);
        set(pose::LEFT_HIP, x + width / 4.0, y + down);
        set(pose::RIGHT_HIP, x - width / 4.0, y + down);
        v
    }

    /// The scale of a diver whose shoulders span `width` image widths.
    fn expected(width: f64) -> f64 {
        width / SHOULDER_WIDTH_M * REFERENCE_SIZE_M / f64::from(ASPECT).sqrt()
    }

    #[test]
    fn hands_alone_locate_the_diver_but_give_no_distance() {
        for layout in [Layout::Holistic, Layout::Hands] {
            let mut f = Frame::empty(layout);
            f.set_part(Part::LeftHand, &hand(0.6, 0.4, 0.05));
            f.set_part(Part::RightHand, &hand(0.7, 0.45, 0.05));
            let d = f.diver_view().expect("a diver box");
            assert!(d.is_valid(), "{d:?}");
            assert!((d.cx - 0.65).abs() < 1e-6, "{d:?}");
            assert_eq!(d.scale, None, "{layout:?}: hands are no distance cue");
            assert_eq!(f.body_scale(), None);
        }
        assert_eq!(Frame::empty(Layout::Holistic).diver_view(), None);
    }

    #[test]
    fn the_pose_gives_the_distance_whatever_the_hands_do() {
        let (width, torso) = (0.12, 0.12 * TORSO_LENGTH_M as f32 / SHOULDER_WIDTH_M as f32);
        let mut f = Frame::empty(Layout::Holistic);
        f.set_part(Part::Pose, &pose_at(0.5, 0.4, width, torso));
        let alone = f.diver_view().unwrap();
        let s = alone.scale.expect("the pose is a distance cue");
        assert!((s - expected(width.into())).abs() < 1e-5, "{s}");
        // Hands raised far out (a sign) grow the box, not the distance cue.
        f.set_part(Part::LeftHand, &hand(0.9, 0.05, 0.05));
        f.set_part(Part::RightHand, &hand(0.1, 0.05, 0.05));
        let signing = f.diver_view().unwrap();
        assert!(signing.size() > 2.0 * alone.size(), "{signing:?} vs {alone:?}");
        assert_eq!(signing.scale, alone.scale);
        // Twice as near, twice the scale.
        f.set_part(Part::Pose, &pose_at(0.5, 0.4, 2.0 * width, 2.0 * torso));
        let near = f.body_scale().unwrap();
        assert!((near - 2.0 * s).abs() < 1e-5, "{near} vs {s}");
    }

    #[test]
    fn foreshortening_one_length_leaves_the_other_to_measure() {
        let (width, torso) = (0.12, 0.12 * TORSO_LENGTH_M as f32 / SHOULDER_WIDTH_M as f32);
        let full = expected(width.into());
        let mut f = Frame::empty(Layout::Holistic);
        // Turned sideways: the shoulders nearly coincide, the torso is whole.
        f.set_part(Part::Pose, &pose_at(0.5, 0.4, 0.01, torso));
        assert!((f.body_scale().unwrap() - full).abs() < 1e-5);
        // Lying towards the camera: the torso collapses, the shoulders are whole.
        f.set_part(Part::Pose, &pose_at(0.5, 0.4, width, 0.0));
        assert!((f.body_scale().unwrap() - full).abs() < 1e-5);
    }

    #[test]
    fn landmarks_outside_the_image_are_no_measure() {
        let mut f = Frame::empty(Layout::Holistic);
        // Close enough that the hips are below the image: the shoulders alone measure.
        f.set_part(Part::Pose, &pose_at(0.5, 0.6, 0.5, 0.5));
        assert!((f.body_scale().unwrap() - expected(0.5)).abs() < 1e-5);
        // A shoulder out of the image: no trustworthy measure at all (the hips need both shoulders too).
        f.set_part(Part::Pose, &pose_at(0.05, 0.3, 0.2, 0.1));
        assert_eq!(f.body_scale(), None);
        assert!(f.diver_view().is_some_and(|d| d.scale.is_none()));
        // A degenerate pose (everything on one spot) is no diver far away.
        f.set_part(Part::Pose, &[0.5; POSE_LANDMARKS * DIMS]);
        assert_eq!(f.body_scale(), None);
    }
}
