//! Image -> model input tensor (ImageToTensorCalculator, OpenCV path): crop a rotated rect out of the
//! RGB frame with keep-aspect-ratio letterboxing, bilinear, and map bytes to a float range.

use opencv::core::{BORDER_CONSTANT, BORDER_REPLICATE, Mat, Scalar, Size};
use opencv::imgproc;
use opencv::prelude::*;

use super::VisionError;
use super::roi::{ImageSize, NormRect, pad_roi};

/// What lies outside the image: zeros (detectors) or the edge pixels repeated (landmark crops).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Border {
    Zero,
    Replicate,
}

/// Tensor geometry and value range of one model input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TensorSpec {
    pub width: i32,
    pub height: i32,
    pub range: (f32, f32),
    pub border: Border,
}

/// A prepared input: NHWC float values, the letterbox padding (left, top, right, bottom) and the
/// padded rect the crop came from.
pub struct Prepared {
    pub data: Vec<f32>,
    pub padding: [f32; 4],
    pub rect: NormRect,
}

/// Reusable buffers for cropping.
#[derive(Default)]
pub struct Cropper {
    warped: Mat,
}

impl Cropper {
    /// Crop `roi` out of `rgb` (CV_8UC3) into a tensor as `spec` says.
    pub fn prepare(&mut self, rgb: &Mat, roi: NormRect, spec: &TensorSpec) -> Result<Prepared, VisionError> {
        let image = ImageSize {
            width: rgb.cols(),
            height: rgb.rows(),
        };
        let (rect, padding) = pad_roi(roi, image, spec.width, spec.height);
        let m = affine_to_tensor(&rect, image, spec.width, spec.height)?;
        let border = match spec.border {
            Border::Zero => BORDER_CONSTANT,
            Border::Replicate => BORDER_REPLICATE,
        };
        imgproc::warp_affine(
            rgb,
            &mut self.warped,
            &m,
            Size::new(spec.width, spec.height),
            imgproc::INTER_LINEAR,
            border,
            Scalar::default(),
        )?;
        let bytes = self.warped.data_bytes()?;
        let (lo, hi) = spec.range;
        let scale = (hi - lo) / 255.0;
        let data = bytes.iter().map(|&b| b as f32 * scale + lo).collect();
        Ok(Prepared { data, padding, rect })
    }
}

/// The affine map from image pixels to tensor pixels that sends the rect's corners to the tensor's
/// corners (what MediaPipe builds with getPerspectiveTransform from `RotatedRect::points`).
fn affine_to_tensor(rect: &NormRect, image: ImageSize, tw: i32, th: i32) -> Result<Mat, VisionError> {
    let [p0, p1, p2, _] = rect.corners_px(image);
    // p1 = top-left -> (0, 0); p2 = top-right -> (tw, 0); p0 = bottom-left -> (0, th).
    let (ux, uy) = ((p2.0 - p1.0) as f64, (p2.1 - p1.1) as f64);
    let (vx, vy) = ((p0.0 - p1.0) as f64, (p0.1 - p1.1) as f64);
    let det = ux * vy - uy * vx;
    if det.abs() < 1e-9 || !det.is_finite() {
        return Err(VisionError::DegenerateRoi);
    }
    // Inverse of [[ux, vx], [uy, vy]].
    let (i00, i01, i10, i11) = (vy / det, -vx / det, -uy / det, ux / det);
    let (sx, sy) = (tw as f64, th as f64);
    let a = [[sx * i00, sx * i01], [sy * i10, sy * i11]];
    let (ox, oy) = (p1.0 as f64, p1.1 as f64);
    let tx = -(a[0][0] * ox + a[0][1] * oy);
    let ty = -(a[1][0] * ox + a[1][1] * oy);
    Ok(Mat::from_slice_2d(&[
        [a[0][0], a[0][1], tx],
        [a[1][0], a[1][1], ty],
    ])?)
}
