//! A pinhole camera on a hovering ROV, and the projection of a skeleton to MediaPipe coordinates.
//!
//! Camera frame: x right, y down, z along the optical axis. Normalised image coordinates: x across the
//! width and y down the height, both 0..1 inside the image (points outside the image fall outside, as
//! MediaPipe reports them). z follows MediaPipe: pose depth relative to the hip centre, hand depth relative
//! to the wrist, both on roughly the scale of x (and negative towards the camera).

use std::f64::consts::TAU;

use nalgebra::{UnitQuaternion, Vector3};
use rand::Rng;

use super::body::Skeleton;
use super::hand::V3;
use crate::keypoints::layout::{HAND_LANDMARKS, POSE_LANDMARKS, hand as hl, pose as pl};

/// Landmark coordinates as MediaPipe writes them.
pub type Point = [f64; 3];

/// A view of the diver for one clip or recording.
#[derive(Debug, Clone, PartialEq)]
pub struct View {
    /// Focal lengths in image widths / heights.
    pub fx: f64,
    pub fy: f64,
    /// Diver world -> camera rotation (camera yaw / pitch / roll relative to the diver).
    pub rot: UnitQuaternion<f64>,
    pub trans: V3,
    /// Station-keeping wobble of the ROV: amplitudes (rad) and rates (Hz), yaw and pitch.
    pub wobble: [f64; 4],
    /// Distance to the diver's chest (m), kept for reports.
    pub distance: f64,
}

/// Per-clip ranges of the view.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewRanges {
    pub distance: (f64, f64),
    /// Largest |yaw| of the diver relative to the camera axis (rad).
    pub yaw: f64,
    pub pitch: f64,
    pub roll: f64,
    /// Camera pitch added to the drawn one (rad, + = the camera above the diver looking down).
    pub pitch_offset: f64,
    /// Horizontal field of view of the lens (degrees).
    pub hfov_deg: (f64, f64),
    /// Where the chest lands in the image (shares of the width and of the height).
    pub centre_x: (f64, f64),
    pub centre_y: (f64, f64),
}

impl Default for ViewRanges {
    fn default() -> Self {
        ViewRanges {
            distance: (1.4, 3.0),
            yaw: 0.6,
            pitch: 0.25,
            roll: 0.15,
            pitch_offset: 0.0,
            hfov_deg: (65.0, 85.0),
            centre_x: (0.36, 0.64),
            centre_y: (0.40, 0.58),
        }
    }
}

impl View {
    /// Draw a view that puts the diver's chest (`chest`, diver world) at a random place near the centre.
    pub fn sample(rng: &mut impl Rng, ranges: &ViewRanges, chest: V3) -> View {
        let hfov: f64 = rng
            .random_range(ranges.hfov_deg.0..ranges.hfov_deg.1)
            .to_radians();
        let fx = 0.5 / (hfov / 2.0).tan();
        let fy = fx * 16.0 / 9.0;
        let distance = rng.random_range(ranges.distance.0..ranges.distance.1);
        let yaw = rng.random_range(-ranges.yaw..ranges.yaw) * rng.random_range(0.3..1.0);
        let pitch = rng.random_range(-ranges.pitch..ranges.pitch) + ranges.pitch_offset;
        let roll = rng.random_range(-ranges.roll..ranges.roll) * rng.random_range(0.0..1.0);
        let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), pitch)
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), yaw);
        let u = rng.random_range(ranges.centre_x.0..ranges.centre_x.1);
        let v = rng.random_range(ranges.centre_y.0..ranges.centre_y.1);
        let trans = V3::new((u - 0.5) / fx, (v - 0.5) / fy, 1.0) * distance - rot * chest;
        let wobble = [
            rng.random_range(0.0..0.02),
            rng.random_range(0.0..0.015),
            rng.random_range(0.1..0.4),
            rng.random_range(0.1..0.4),
        ];
        View {
            fx,
            fy,
            rot,
            trans,
            wobble,
            distance,
        }
    }

    fn rot_at(&self, t: f64) -> UnitQuaternion<f64> {
        let w = &self.wobble;
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), w[0] * (TAU * w[2] * t).sin())
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), w[1] * (TAU * w[3] * t + 1.0).sin())
            * self.rot
    }
}

/// One frame of perfect detections, before any degradation.
#[derive(Debug, Clone, PartialEq)]
pub struct Rendered {
    pub pose: [Point; POSE_LANDMARKS],
    /// `[left, right]`.
    pub hands: [[Point; HAND_LANDMARKS]; 2],
    /// Whether each hand is inside the image (a detector cannot find it otherwise).
    pub hand_visible: [bool; 2],
    /// How well each hand shows (0..1): its extent in the image against its extent were it seen
    /// face-on. A hand pointing at the camera is foreshortened and hard to detect.
    pub hand_quality: [f64; 2],
    /// Whether the shoulders are inside the image.
    pub pose_visible: bool,
}

fn inside(p: &Point, margin: f64) -> bool {
    (-margin..=1.0 + margin).contains(&p[0]) && (-margin..=1.0 + margin).contains(&p[1])
}

/// Project a skeleton at time `t` (seconds, for the wobble).
pub fn render(view: &View, sk: &Skeleton, t: f64) -> Rendered {
    let rot = view.rot_at(t);
    let cam = |p: &V3| rot * p + view.trans;
    let xy = |c: &V3| {
        [
            0.5 + view.fx * c.x / c.z.max(0.05),
            0.5 + view.fy * c.y / c.z.max(0.05),
        ]
    };

    let hip = (cam(&sk.pose[pl::LEFT_HIP]) + cam(&sk.pose[pl::RIGHT_HIP])) * 0.5;
    let mut pose = [[0.0; 3]; POSE_LANDMARKS];
    for (dst, p) in pose.iter_mut().zip(sk.pose.iter()) {
        let c = cam(p);
        let [x, y] = xy(&c);
        *dst = [x, y, view.fx * (c.z - hip.z) / hip.z];
    }
    let mut hands = [[[0.0; 3]; HAND_LANDMARKS]; 2];
    let mut hand_visible = [false; 2];
    let mut hand_quality = [0.0; 2];
    for side in 0..2 {
        let wrist = cam(&sk.hands[side][hl::WRIST]);
        for (dst, p) in hands[side].iter_mut().zip(sk.hands[side].iter()) {
            let c = cam(p);
            let [x, y] = xy(&c);
            *dst = [x, y, view.fx * (c.z - wrist.z) / wrist.z];
        }
        let h = &hands[side];
        hand_visible[side] = wrist.z > 0.2
            && inside(&h[hl::WRIST], 0.0)
            && inside(&h[hl::MIDDLE_MCP], 0.0)
            && inside(&h[hl::INDEX_TIP], 0.03);
    }
    for side in 0..2 {
        let wrist = cam(&sk.hands[side][hl::WRIST]);
        let size = (sk.hands[side][hl::MIDDLE_MCP] - sk.hands[side][hl::WRIST]).norm();
        let face_on = view.fx * size / wrist.z.max(0.05);
        let h = &hands[side];
        let d = |i: usize| {
            ((h[i][0] - h[0][0]).powi(2) + ((h[i][1] - h[0][1]) * view.fy / view.fx).powi(2)).sqrt()
        };
        let extent = d(hl::MIDDLE_MCP).max(d(hl::INDEX_MCP)).max(d(hl::PINKY_MCP));
        hand_quality[side] = (extent / face_on.max(1e-6)).clamp(0.0, 1.0);
    }
    let pose_visible = inside(&pose[pl::LEFT_SHOULDER], 0.02) && inside(&pose[pl::RIGHT_SHOULDER], 0.02);
    Rendered {
        pose,
        hands,
        hand_visible,
        hand_quality,
        pose_visible,
    }
}
