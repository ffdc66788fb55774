//! The diver seen from another direction: the keypoints turned in depth, as a camera above or beside
//! the diver sees them (or a diver who faces the camera less squarely than the recorded one).
//!
//! The view of `geometry` changes the picture in its plane (roll, distance, position, a stretch); a
//! camera that looks down at the diver, as an ROV above her does, foreshortens her torso and shows her
//! hands from above, which no change in the picture's plane makes. MediaPipe gives each landmark a
//! depth on the scale of x (the pose's relative to the hip centre, a hand's relative to its wrist), so
//! the landmarks are points in space under a weak-perspective camera: [`Turn`] turns them about the
//! diver's centre (yaw about the picture's vertical, then pitch about its horizontal) and projects them
//! back. A hand's depth is placed on its pose wrist's (on the body's plane without a pose), and every
//! depth is made relative again as MediaPipe writes it. Only detected parts are touched.

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::geometry::{P3, add, clip_centre, get, put, sub, symmetric};
use crate::keypoints::layout::pose;
use crate::keypoints::normalise::ASPECT;
use crate::keypoints::{Frame, Part};

/// Ranges a [`Turn`] is drawn from, once per clip: uniform in +-each, in degrees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TurnRange {
    /// Camera pitch (+ looks down at the diver from above).
    pub max_pitch_deg: f32,
    /// Camera yaw about the diver (an orbit).
    pub max_yaw_deg: f32,
}

impl TurnRange {
    pub fn sample(&self, frames: &[Frame], rng: &mut impl Rng) -> Turn {
        Turn {
            centre: clip_centre(frames),
            pitch: symmetric(rng, self.max_pitch_deg).to_radians(),
            yaw: symmetric(rng, self.max_yaw_deg).to_radians(),
        }
    }
}

/// A turn in depth about `centre` (image coordinates, at the hips' depth), in radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Turn {
    pub centre: [f32; 2],
    pub pitch: f32,
    pub yaw: f32,
}

/// A [`Turn`] ready to apply: its centre in isotropic coordinates and the sines and cosines of its
/// angles, worked out once per frame rather than per landmark.
struct Rotation {
    centre: P3,
    yaw: (f32, f32),
    pitch: (f32, f32),
}

impl Rotation {
    fn rotate(&self, p: P3) -> P3 {
        let d = sub(p, self.centre);
        let ((sy, cy), (sp, cp)) = (self.yaw, self.pitch);
        let (x, z) = (cy * d[0] + sy * d[2], -sy * d[0] + cy * d[2]);
        let (y, z) = (cp * d[1] - sp * z, sp * d[1] + cp * z);
        add([x, y, z], self.centre)
    }

    /// Turn one part's landmarks whose depths are relative to `depth` (against the hip centre).
    fn turn_part(&self, v: &mut [f32], depth: f32) {
        for l in 0..v.len() / 3 {
            let mut p = get(v, l);
            p[2] += depth;
            put(v, l, self.rotate(p));
        }
    }
}

impl Turn {
    /// Turn every present part of `f` (module docs).
    pub fn apply(&self, f: &mut Frame) {
        let r = Rotation {
            centre: [self.centre[0], self.centre[1] * ASPECT, 0.0],
            yaw: self.yaw.sin_cos(),
            pitch: self.pitch.sin_cos(),
        };
        let mut wrist_depth = [0.0f32; 2];
        if let Some(v) = f.part(Part::Pose) {
            let mut v = v.to_vec();
            wrist_depth = [pose::LEFT_WRIST, pose::RIGHT_WRIST].map(|l| v[l * 3 + 2]);
            r.turn_part(&mut v, 0.0);
            let hips = (v[pose::LEFT_HIP * 3 + 2] + v[pose::RIGHT_HIP * 3 + 2]) / 2.0;
            v.chunks_exact_mut(3).for_each(|p| p[2] -= hips);
            f.set_part(Part::Pose, &v);
        }
        for (part, depth) in [Part::LeftHand, Part::RightHand].into_iter().zip(wrist_depth) {
            let Some(v) = f.part(part) else { continue };
            let mut v = v.to_vec();
            r.turn_part(&mut v, depth);
            let wrist = v[2];
            v.chunks_exact_mut(3).for_each(|p| p[2] -= wrist);
            f.set_part(part, &v);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::keypoints::Layout;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// A diver standing square to the camera: shoulders 0.1 wide at y 0.4, hips at y 0.6, every depth 0;
    /// a right hand whose fingers point at the camera (depth -0.02 per landmark).
    fn frame(with_pose: bool) -> Frame {
        let mut f = Frame::empty(Layout::Holistic);
        if with_pose {
            let mut p = vec![0.0f32; 99];
            for l in 0..33 {
                p[l * 3] = 0.5;
                p[l * 3 + 1] = 0.5;
            }
            let mut at = |l: usize, x: f32, y: f32| {
                p[l * 3] = x;
                p[l * 3 + 1] = y;
            };
            at(pose::LEFT_SHOULDER, 0.55, 0.4);
            at(pose::RIGHT_SHOULDER, 0.45, 0.4);
            at(pose::LEFT_HIP, 0.54, 0.6);
            at(pose::RIGHT_HIP, 0.46, 0.6);
            at(pose::RIGHT_WRIST, 0.4, 0.3);
            f.set_part(Part::Pose, &p);
        }
        let h: Vec<f32> = (0..21)
            .flat_map(|l| [0.4, 0.3 - 0.002 * l as f32, -0.02 * l as f32])
            .collect();
        f.set_part(Part::RightHand, &h);
        f
    }

    fn y(f: &Frame, part: Part, l: usize) -> f32 {
        f.part(part).unwrap()[l * 3 + 1]
    }

    #[test]
    fn no_turn_changes_nothing() {
        for with_pose in [true, false] {
            let f = frame(with_pose);
            let mut g = f.clone();
            Turn {
                centre: [0.5, 0.5],
                pitch: 0.0,
                yaw: 0.0,
            }
            .apply(&mut g);
            let (a, b) = (f.values(), g.values());
            assert!(a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-6));
        }
    }

    #[test]
    fn a_camera_above_foreshortens_the_torso_and_keeps_depths_relative() {
        let f = frame(true);
        let mut g = f.clone();
        let pitch = 0.5f32;
        Turn {
            centre: [0.5, 0.5],
            pitch,
            yaw: 0.0,
        }
        .apply(&mut g);
        let torso = |f: &Frame| y(f, Part::Pose, pose::LEFT_HIP) - y(f, Part::Pose, pose::LEFT_SHOULDER);
        assert!(
            (torso(&g) / torso(&f) - pitch.cos()).abs() < 1e-4,
            "{} {}",
            torso(&g),
            torso(&f)
        );
        // The shoulder width, along the turn's axis, is unchanged.
        let x = |f: &Frame, l: usize| f.part(Part::Pose).unwrap()[l * 3];
        let width = |f: &Frame| x(f, pose::LEFT_SHOULDER) - x(f, pose::RIGHT_SHOULDER);
        assert!((width(&g) - width(&f)).abs() < 1e-6);
        // Depths as MediaPipe writes them: the hip centre's and the hand's wrist's are 0.
        let p = g.part(Part::Pose).unwrap();
        assert!((p[pose::LEFT_HIP * 3 + 2] + p[pose::RIGHT_HIP * 3 + 2]).abs() < 1e-6);
        assert_eq!(g.part(Part::RightHand).unwrap()[2], 0.0);
        // Fingers pointing at the camera fall in the picture seen from above (what is nearer the camera
        // horizontally lies lower in a picture taken looking down).
        let tip = |f: &Frame| y(f, Part::RightHand, 20) - y(f, Part::RightHand, 0);
        assert!(tip(&g) > tip(&f), "{} {}", tip(&g), tip(&f));
        // A missing part stays missing.
        assert!(!g.is_present(Part::LeftHand));
    }

    #[test]
    fn drawn_turns_stay_in_range_and_are_seeded() {
        let r = TurnRange {
            max_pitch_deg: 30.0,
            max_yaw_deg: 20.0,
        };
        let clip = vec![frame(true); 4];
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let turns: Vec<Turn> = (0..200).map(|_| r.sample(&clip, &mut rng)).collect();
        assert!(
            turns
                .iter()
                .all(|t| t.pitch.abs() <= 30f32.to_radians() && t.yaw.abs() <= 20f32.to_radians())
        );
        assert!(turns.iter().any(|t| t.pitch > 0.4) && turns.iter().any(|t| t.pitch < -0.4));
        let again = r.sample(&clip, &mut ChaCha8Rng::seed_from_u64(9));
        assert_eq!(again, turns[0]);
    }
}
