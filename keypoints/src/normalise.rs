//! Per-feature standardisation (zero mean, unit variance) as in the paper, fitted on training frames
//! only and ignoring missing parts, optionally after moving the keypoints into the diver's own frame.
//!
//! Two coordinate frames ([`Coords`]):
//!
//! - `image` (the paper's, and the default of every bundle written before the option existed): the raw
//!   image coordinates are standardised as they are, so where the diver stands in the picture and how far
//!   from the camera are part of every feature.
//! - `body`: before standardising, the pose is centred on the shoulder midpoint and scaled by the shoulder
//!   width; each hand is described by its shape (landmarks 1-20 relative to its wrist, scaled by its palm
//!   length) and by where its wrist is relative to the shoulders (landmark 0, scaled by the shoulder
//!   width; unknown, so left at the training mean, when the pose is missing). A diver's position and
//!   distance then no longer move the features, which is what lets models trained on some divers carry
//!   over to others (docs/arbiter.md, Measurements).

use serde::{Deserialize, Serialize};

use super::frame::Frame;
use super::layout::{Layout, Part};

/// Smallest standard deviation used, so that constant features do not blow up.
const MIN_STD: f32 = 1e-6;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NormaliseError {
    #[error(
        "normalisation statistics have {mean} means and {std} deviations; both must equal the frame length {expected}"
    )]
    Shape {
        mean: usize,
        std: usize,
        expected: usize,
    },
    #[error("normalisation statistic {index} is not finite or not positive (std {std})")]
    BadStd { index: usize, std: f32 },
    #[error("no frame with {0} present to fit normalisation on")]
    NoData(&'static str),
}

/// Image height over width: y is a share of the image height and x of its width, so distances are
/// measured with y scaled by this (16:9 footage, MediaPipe's usual input and the synthetic camera's).
pub const ASPECT: f32 = 9.0 / 16.0;

/// Shoulder widths and palm lengths below this (in image widths) are degenerate detections: the part is
/// treated as missing in the body frame rather than blown up by a division by almost zero.
const MIN_SCALE: f32 = 1e-3;

const SHOULDER_L: usize = 11;
const SHOULDER_R: usize = 12;
const WRIST: usize = 0;
const MIDDLE_MCP: usize = 9;

/// The coordinate frame keypoints are standardised in (see the module documentation).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Coords {
    /// Raw image coordinates (the paper's normalisation).
    #[default]
    Image,
    /// Body-centred pose, hand shapes relative to their wrist, wrists relative to the shoulders.
    Body,
}

impl Coords {
    pub fn name(self) -> &'static str {
        match self {
            Coords::Image => "image",
            Coords::Body => "body",
        }
    }

    fn is_image(&self) -> bool {
        *self == Coords::Image
    }
}

/// Per-feature mean and standard deviation for one layout, in one coordinate frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Normaliser {
    pub layout: Layout,
    /// Absent in bundles written before the option existed: those standardise image coordinates, and
    /// an image-frame normaliser is written without the field, so such bundles stay byte for byte.
    #[serde(default, skip_serializing_if = "Coords::is_image")]
    pub coords: Coords,
    pub mean: Vec<f32>,
    pub std: Vec<f32>,
}

impl Normaliser {
    /// Mean 0, deviation 1: the identity.
    pub fn identity(layout: Layout) -> Normaliser {
        Normaliser {
            layout,
            coords: Coords::Image,
            mean: vec![0.0; layout.len()],
            std: vec![1.0; layout.len()],
        }
    }

    /// Fit on frames in image coordinates (the paper's normalisation); see [`Normaliser::fit_in`].
    pub fn fit<'a>(
        layout: Layout,
        frames: impl IntoIterator<Item = &'a Frame>,
    ) -> Result<Normaliser, NormaliseError> {
        Self::fit_in(layout, Coords::Image, frames)
    }

    /// Fit on frames in the given coordinate frame, counting each feature only over frames where it is
    /// defined (its part present; for a wrist in the body frame, the pose present too). A feature never
    /// defined keeps mean 0 and deviation 1.
    pub fn fit_in<'a>(
        layout: Layout,
        coords: Coords,
        frames: impl IntoIterator<Item = &'a Frame>,
    ) -> Result<Normaliser, NormaliseError> {
        let n = layout.len();
        let (mut sum, mut sq, mut count) = (vec![0f64; n], vec![0f64; n], vec![0u64; n]);
        for f in frames {
            // `features` emits each defined feature once per frame, so summing as it emits is exact.
            features(layout, coords, parts_of(f), |i, v| {
                let v = v as f64;
                sum[i] += v;
                sq[i] += v * v;
                count[i] += 1;
            });
        }
        if count.iter().all(|c| *c == 0) {
            return Err(NormaliseError::NoData("any part"));
        }
        let mut mean = vec![0f32; n];
        let mut std = vec![1f32; n];
        for i in 0..n {
            if count[i] == 0 {
                continue;
            }
            let m = sum[i] / count[i] as f64;
            let var = (sq[i] / count[i] as f64 - m * m).max(0.0);
            mean[i] = m as f32;
            std[i] = (var.sqrt() as f32).max(MIN_STD);
        }
        Ok(Normaliser {
            layout,
            coords,
            mean,
            std,
        })
    }

    /// Check shapes and values (after deserialising from a bundle, say).
    pub fn validate(&self) -> Result<(), NormaliseError> {
        let expected = self.layout.len();
        if self.mean.len() != expected || self.std.len() != expected {
            return Err(NormaliseError::Shape {
                mean: self.mean.len(),
                std: self.std.len(),
                expected,
            });
        }
        for (index, &std) in self.std.iter().enumerate() {
            if !(std.is_finite() && std > 0.0 && self.mean[index].is_finite()) {
                return Err(NormaliseError::BadStd { index, std });
            }
        }
        Ok(())
    }

    /// Write the normalised frame into `out` (length = layout length). Missing parts become 0, which is
    /// the training mean: they carry no evidence, and the frame's presence flags still say they are missing.
    pub fn apply_into(&self, frame: &Frame, out: &mut [f32]) {
        debug_assert_eq!(out.len(), self.layout.len());
        self.apply_parts_into(parts_of(frame), out);
    }

    /// Like [`Normaliser::apply_into`] from the detected parts' values (`Part::ALL` order: pose, left
    /// hand, right hand; `None` when missing or not to be used), which may come from a frame of another
    /// layout (holistic data for a hands model). Allocation-free, for the engine's hot path.
    pub fn apply_parts_into(&self, parts: [Option<&[f32]>; 3], out: &mut [f32]) {
        out.fill(0.0);
        features(self.layout, self.coords, parts, |i, v| {
            out[i] = (v - self.mean[i]) / self.std[i]
        });
    }

    /// The normalised values of a frame.
    pub fn apply(&self, frame: &Frame) -> Vec<f32> {
        let mut out = vec![0.0; self.layout.len()];
        self.apply_into(frame, &mut out);
        out
    }
}

fn parts_of(frame: &Frame) -> [Option<&[f32]>; 3] {
    Part::ALL.map(|p| frame.part(p))
}

/// Calls `emit(index, value)` for every feature of `parts` defined in `coords` (layout indices, before
/// standardising).
fn features(layout: Layout, coords: Coords, parts: [Option<&[f32]>; 3], mut emit: impl FnMut(usize, f32)) {
    match coords {
        Coords::Image => {
            for (part, src) in Part::ALL.iter().zip(parts) {
                if let (Some(range), Some(src)) = (layout.range(*part), src) {
                    for (i, v) in range.zip(src) {
                        emit(i, *v);
                    }
                }
            }
        }
        Coords::Body => body_features(layout, parts, emit),
    }
}

/// Where the shoulders are and how wide apart, from pose landmarks (x, y scaled by [`ASPECT`]).
fn shoulders(pose: &[f32]) -> Option<([f32; 2], f32)> {
    let at = |l: usize| [pose[l * 3], pose[l * 3 + 1] * ASPECT];
    let (a, b) = (at(SHOULDER_L), at(SHOULDER_R));
    let width = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
    (width.is_finite() && width >= MIN_SCALE).then_some(([(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0], width))
}

/// Calls `emit(index, value)` for every feature defined in the body frame (layout indices). Features
/// not emitted (missing parts, a wrist without a pose, the hand wrist's z, which MediaPipe fixes at 0)
/// carry no evidence.
fn body_features(layout: Layout, parts: [Option<&[f32]>; 3], mut emit: impl FnMut(usize, f32)) {
    let [pose, left, right] = parts;
    let body = pose.and_then(shoulders);
    if let (Some(range), Some(src), Some((centre, width))) = (layout.range(Part::Pose), pose, body) {
        for (l, p) in src.chunks_exact(3).enumerate() {
            let i = range.start + l * 3;
            emit(i, (p[0] - centre[0]) / width);
            emit(i + 1, (p[1] * ASPECT - centre[1]) / width);
            emit(i + 2, p[2] / width);
        }
    }
    for (part, src) in [(Part::LeftHand, left), (Part::RightHand, right)] {
        let (Some(range), Some(h)) = (layout.range(part), src) else {
            continue;
        };
        let d = |k: usize| h[MIDDLE_MCP * 3 + k] - h[WRIST * 3 + k];
        let palm = (d(0).powi(2) + (d(1) * ASPECT).powi(2) + d(2).powi(2)).sqrt();
        if !(palm.is_finite() && palm >= MIN_SCALE) {
            continue;
        }
        let base = range.start;
        let wrist = [h[0], h[1], h[2]];
        for (l, p) in h.chunks_exact(3).enumerate().skip(1) {
            let i = base + l * 3;
            emit(i, (p[0] - wrist[0]) / palm);
            emit(i + 1, (p[1] - wrist[1]) * ASPECT / palm);
            emit(i + 2, (p[2] - wrist[2]) / palm);
        }
        if let Some((centre, width)) = body {
            emit(base, (wrist[0] - centre[0]) / width);
            emit(base + 1, (wrist[1] * ASPECT - centre[1]) / width);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fit_ignores_missing_parts() {
        let mut a = Frame::empty(Layout::Hands);
        a.set_part(Part::LeftHand, &[1.0; 63]);
        let mut b = Frame::empty(Layout::Hands);
        b.set_part(Part::LeftHand, &[3.0; 63]);
        b.set_part(Part::RightHand, &[5.0; 63]);
        let n = Normaliser::fit(Layout::Hands, [&a, &b]).unwrap();
        assert!((n.mean[0] - 2.0).abs() < 1e-6 && (n.std[0] - 1.0).abs() < 1e-6);
        // The right hand was seen once: mean 5, the deviation floor.
        assert!((n.mean[70] - 5.0).abs() < 1e-6);
        n.validate().unwrap();
        let out = n.apply(&a);
        assert!((out[0] + 1.0).abs() < 1e-6);
        assert!(out[63..].iter().all(|v| *v == 0.0), "missing part stays at zero");
    }

    #[test]
    fn validate_rejects_bad_stats() {
        let mut n = Normaliser::identity(Layout::Hands);
        n.std[3] = 0.0;
        assert!(matches!(
            n.validate(),
            Err(NormaliseError::BadStd { index: 3, .. })
        ));
        n.std.pop();
        assert!(matches!(n.validate(), Err(NormaliseError::Shape { .. })));
    }

    /// A holistic frame with every landmark at a distinct, deterministic spot; `dx`, `dy` move and `k`
    /// scales the whole diver in the picture, as standing elsewhere or further away would.
    fn diver(dx: f32, dy: f32, k: f32, pose: bool) -> Frame {
        let mut f = Frame::empty(Layout::Holistic);
        let spot = |i: usize, j: usize| ((i * 7 + j * 3) % 11) as f32 / 40.0 + j as f32 * 0.01;
        let place = |n: usize, salt: usize| -> Vec<f32> {
            (0..n)
                .flat_map(|l| {
                    let (x, y, z) = (spot(l + salt, 0), spot(l + salt, 1), spot(l + salt, 2) - 0.1);
                    [0.5 + (x - 0.15) * k + dx, 0.5 + (y - 0.15) * k + dy, z * k]
                })
                .collect()
        };
        if pose {
            f.set_part(Part::Pose, &place(33, 0));
        }
        f.set_part(Part::LeftHand, &place(21, 5));
        f.set_part(Part::RightHand, &place(21, 9));
        f
    }

    #[test]
    fn body_frame_ignores_where_the_diver_stands_and_how_far() {
        // Unit statistics, so that the comparison is of the coordinate frames themselves.
        let body = Normaliser {
            coords: Coords::Body,
            ..Normaliser::identity(Layout::Holistic)
        };
        let (a, b) = (
            body.apply(&diver(0.0, 0.0, 1.0, true)),
            body.apply(&diver(0.2, 0.1, 1.6, true)),
        );
        let worst = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(0f32, f32::max);
        assert!(worst < 1e-4, "moved and scaled diver differs by {worst}");
        assert!(
            a.iter().any(|v| v.abs() > 0.5),
            "the body frame still carries the pose"
        );
        // In image coordinates the same two frames differ: the invariance is the body frame's.
        let img = Normaliser::identity(Layout::Holistic);
        let (a, b) = (
            img.apply(&diver(0.0, 0.0, 1.0, true)),
            img.apply(&diver(0.2, 0.1, 1.6, true)),
        );
        assert!(a.iter().zip(&b).any(|(x, y)| (x - y).abs() > 0.1));
        // Fitting in the body frame: standardised, defined features only.
        let frames: Vec<Frame> = (0..6)
            .map(|i| diver(0.02 * i as f32, 0.0, 1.0 + 0.1 * i as f32, i % 2 == 0))
            .collect();
        let fitted = Normaliser::fit_in(Layout::Holistic, Coords::Body, &frames).unwrap();
        fitted.validate().unwrap();
        assert_eq!(fitted.coords, Coords::Body);
        assert_eq!(
            (fitted.mean[101], fitted.std[101]),
            (0.0, 1.0),
            "hand wrist z is never defined"
        );
    }

    #[test]
    fn body_frame_without_pose_keeps_hand_shapes_and_drops_wrist_positions() {
        let frames: Vec<Frame> = (0..4).map(|i| diver(0.01 * i as f32, 0.0, 1.0, true)).collect();
        let n = Normaliser::fit_in(Layout::Holistic, Coords::Body, &frames).unwrap();
        let with = n.apply(&diver(0.0, 0.0, 1.0, true));
        let without = n.apply(&diver(0.0, 0.0, 1.0, false));
        assert!(
            without[..99].iter().all(|v| *v == 0.0),
            "missing pose stays at zero"
        );
        for base in [99, 162] {
            assert_eq!(
                &without[base..base + 3],
                &[0.0; 3],
                "wrist position needs the shoulders"
            );
            assert_eq!(
                &without[base + 3..base + 63],
                &with[base + 3..base + 63],
                "shape is pose-free"
            );
        }
        // The hands layout has no pose at all: shapes only, and a finite result.
        let hands: Vec<Frame> = frames
            .iter()
            .map(|f| {
                let mut h = Frame::empty(Layout::Hands);
                for part in [Part::LeftHand, Part::RightHand] {
                    h.set_part(part, f.part(part).unwrap());
                }
                h
            })
            .collect();
        let h = Normaliser::fit_in(Layout::Hands, Coords::Body, &hands).unwrap();
        let out = h.apply(&hands[0]);
        assert!(out.iter().all(|v| v.is_finite()) && out[..3].iter().all(|v| *v == 0.0));
    }

    #[test]
    fn degenerate_scales_count_as_missing_not_infinite() {
        let mut f = diver(0.0, 0.0, 1.0, true);
        f.set_part(Part::Pose, &[0.5; 99]); // both shoulders on one spot
        f.set_part(Part::LeftHand, &[0.3; 63]); // a hand collapsed to a point
        let n = Normaliser::fit_in(Layout::Holistic, Coords::Body, [&diver(0.0, 0.0, 1.0, true)]).unwrap();
        let out = n.apply(&f);
        assert!(out.iter().all(|v| v.is_finite()));
        assert!(out[..162].iter().all(|v| *v == 0.0));
    }

    #[test]
    fn old_bundles_read_as_image_frame_and_are_written_unchanged() {
        let old = r#"{"layout":"hands","mean":[0.0],"std":[1.0]}"#;
        let n: Normaliser = serde_json::from_str(old).unwrap();
        assert_eq!(n.coords, Coords::Image);
        assert_eq!(serde_json::to_string(&n).unwrap(), old);
        let body = Normaliser {
            coords: Coords::Body,
            ..n
        };
        let text = serde_json::to_string(&body).unwrap();
        assert!(text.contains(r#""coords":"body""#), "{text}");
        assert_eq!(serde_json::from_str::<Normaliser>(&text).unwrap(), body);
    }

    #[test]
    fn image_frame_apply_parts_matches_apply() {
        let frames: Vec<Frame> = (0..3).map(|i| diver(0.01 * i as f32, 0.0, 1.0, true)).collect();
        let n = Normaliser::fit(Layout::Holistic, &frames).unwrap();
        let f = diver(0.05, 0.02, 1.1, true);
        let mut out = vec![0.0; 225];
        n.apply_parts_into([f.part(Part::Pose), None, f.part(Part::RightHand)], &mut out);
        let full = n.apply(&f);
        assert_eq!(&out[..99], &full[..99]);
        assert!(out[99..162].iter().all(|v| *v == 0.0));
        assert_eq!(&out[162..], &full[162..]);
    }
}
