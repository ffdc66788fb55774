//! Regions of interest: MediaPipe's `NormalizedRect` and the calculators that build, move and project
//! them (RectTransformation, DetectionsToRects, AlignmentPointsRects, LandmarkProjection,
//! HandLandmarksToRect). Pure geometry in f32, in MediaPipe's conventions: normalised image coordinates,
//! y down, rotation in radians clockwise on screen.

use std::f32::consts::PI;

/// A rotated rectangle in normalised image coordinates (`width` is a fraction of the image width,
/// `height` of the image height).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NormRect {
    pub x_center: f32,
    pub y_center: f32,
    pub width: f32,
    pub height: f32,
    pub rotation: f32,
}

/// Image size in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ImageSize {
    pub width: i32,
    pub height: i32,
}

impl ImageSize {
    pub fn w(self) -> f32 {
        self.width as f32
    }
    pub fn h(self) -> f32 {
        self.height as f32
    }
}

/// Wrap an angle into [-pi, pi).
pub fn normalize_radians(angle: f32) -> f32 {
    angle - 2.0 * PI * ((angle - (-PI)) / (2.0 * PI)).floor()
}

/// Rotation that turns the vector start -> end (pixels) to `target` (radians; pi/2 = pointing up).
pub fn rotation_to_target(start: (f32, f32), end: (f32, f32), target: f32) -> f32 {
    normalize_radians(target - (-(end.1 - start.1)).atan2(end.0 - start.0))
}

/// RectTransformationCalculator options.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RectTransform {
    pub scale_x: f32,
    pub scale_y: f32,
    pub shift_x: f32,
    pub shift_y: f32,
    pub square_long: bool,
}

impl RectTransform {
    pub const fn new(scale: f32, shift_y: f32) -> RectTransform {
        RectTransform {
            scale_x: scale,
            scale_y: scale,
            shift_x: 0.0,
            shift_y,
            square_long: true,
        }
    }
}

impl NormRect {
    /// Shift along the rect's own axes, make square on the long side (in pixels), scale.
    pub fn transform(self, t: &RectTransform, image: ImageSize) -> NormRect {
        let (iw, ih) = (image.w(), image.h());
        let mut r = self;
        if r.rotation == 0.0 {
            r.x_center += r.width * t.shift_x;
            r.y_center += r.height * t.shift_y;
        } else {
            let (s, c) = r.rotation.sin_cos();
            let x_shift = (iw * r.width * t.shift_x * c - ih * r.height * t.shift_y * s) / iw;
            let y_shift = (iw * r.width * t.shift_x * s + ih * r.height * t.shift_y * c) / ih;
            r.x_center += x_shift;
            r.y_center += y_shift;
        }
        if t.square_long {
            let long_side = (r.width * iw).max(r.height * ih);
            r.width = long_side / iw;
            r.height = long_side / ih;
        }
        r.width *= t.scale_x;
        r.height *= t.scale_y;
        r
    }

    /// Map a point given in the rect's own unit square (0..1, 0..1) back to normalised image coordinates
    /// (LandmarkProjectionCalculator). Returns (x, y, z scale) where z is multiplied by the rect width.
    pub fn project(&self, x: f32, y: f32) -> (f32, f32) {
        let (px, py) = (x - 0.5, y - 0.5);
        let (s, c) = self.rotation.sin_cos();
        let nx = c * px - s * py;
        let ny = s * px + c * py;
        (nx * self.width + self.x_center, ny * self.height + self.y_center)
    }

    /// The four corners in pixels, in OpenCV `RotatedRect::points` order: bottom-left, top-left,
    /// top-right, bottom-right (for rotation 0).
    pub fn corners_px(&self, image: ImageSize) -> [(f32, f32); 4] {
        let (cx, cy) = (self.x_center * image.w(), self.y_center * image.h());
        let (w, h) = (self.width * image.w(), self.height * image.h());
        // OpenCV takes the angle in degrees and back; keep the same float path.
        let deg = self.rotation * 180.0 / PI;
        let rad = deg as f64 * std::f64::consts::PI / 180.0;
        let b = (rad.cos() * 0.5) as f32;
        let a = (rad.sin() * 0.5) as f32;
        let p0 = (cx - a * h - b * w, cy + b * h - a * w);
        let p1 = (cx + a * h - b * w, cy - b * h - a * w);
        let p2 = (2.0 * cx - p0.0, 2.0 * cy - p0.1);
        let p3 = (2.0 * cx - p1.0, 2.0 * cy - p1.1);
        [p0, p1, p2, p3]
    }

    /// Does the point (normalised) fall inside the rect enlarged by `margin` (fraction of its size)?
    pub fn contains(&self, x: f32, y: f32, margin: f32, image: ImageSize) -> bool {
        let (dx, dy) = ((x - self.x_center) * image.w(), (y - self.y_center) * image.h());
        let (s, c) = (-self.rotation).sin_cos();
        let lx = c * dx - s * dy;
        let ly = s * dx + c * dy;
        let hw = self.width * image.w() * (0.5 + margin);
        let hh = self.height * image.h() * (0.5 + margin);
        lx.abs() <= hw && ly.abs() <= hh
    }
}

/// ImageToTensorCalculator's PadRoi for `keep_aspect_ratio`: grow the rect (pixels) to the tensor's aspect
/// ratio. Returns the padded rect and the letterbox padding (left, top, right, bottom) as fractions.
pub fn pad_roi(roi: NormRect, image: ImageSize, tensor_w: i32, tensor_h: i32) -> (NormRect, [f32; 4]) {
    let tensor_aspect = tensor_h as f32 / tensor_w as f32;
    let (w_px, h_px) = (roi.width * image.w(), roi.height * image.h());
    let roi_aspect = h_px / w_px;
    let (new_w, new_h, hpad, vpad);
    if tensor_aspect > roi_aspect {
        new_w = w_px;
        new_h = w_px * tensor_aspect;
        hpad = 0.0;
        vpad = (1.0 - roi_aspect / tensor_aspect) / 2.0;
    } else {
        new_w = h_px / tensor_aspect;
        new_h = h_px;
        hpad = (1.0 - tensor_aspect / roi_aspect) / 2.0;
        vpad = 0.0;
    }
    let padded = NormRect {
        width: new_w / image.w(),
        height: new_h / image.h(),
        ..roi
    };
    (padded, [hpad, vpad, hpad, vpad])
}

/// Undo letterbox padding on a point in tensor-normalised coordinates.
pub fn remove_letterbox(x: f32, y: f32, pad: &[f32; 4]) -> (f32, f32) {
    let (l, t) = (pad[0], pad[1]);
    let lr = pad[0] + pad[2];
    let tb = pad[1] + pad[3];
    ((x - l) / (1.0 - lr), (y - t) / (1.0 - tb))
}

/// The whole image as a rect (the detectors' input region).
pub fn full_image() -> NormRect {
    NormRect {
        x_center: 0.5,
        y_center: 0.5,
        width: 1.0,
        height: 1.0,
        rotation: 0.0,
    }
}

/// AlignmentPointsRectsCalculator: a square rect centred on `center` whose side is twice the distance to
/// `scale` (pixels), rotated so that center -> scale points at `target`.
pub fn alignment_rect(center: (f32, f32), scale: (f32, f32), target: f32, image: ImageSize) -> NormRect {
    let (x0, y0) = (center.0 * image.w(), center.1 * image.h());
    let (x1, y1) = (scale.0 * image.w(), scale.1 * image.h());
    let box_size = ((x1 - x0).powi(2) + (y1 - y0).powi(2)).sqrt() * 2.0;
    NormRect {
        x_center: x0 / image.w(),
        y_center: y0 / image.h(),
        width: box_size / image.w(),
        height: box_size / image.h(),
        rotation: rotation_to_target((x0, y0), (x1, y1), target),
    }
}

/// HandLandmarksToRectCalculator on the 21 hand landmarks (normalised x, y): the rotated bounding box of
/// the wrist and the base joints of the fingers, oriented from the wrist to the middle of the palm.
pub fn hand_landmarks_rect(lm: &[[f32; 3]], image: ImageSize) -> NormRect {
    // Wrist, thumb CMC/MCP/IP, and the two lowest joints of each finger.
    const PARTIAL: [usize; 12] = [0, 1, 2, 3, 5, 6, 9, 10, 13, 14, 17, 18];
    let (iw, ih) = (image.w(), image.h());
    let px = |i: usize| (lm[i][0] * iw, lm[i][1] * ih);
    let (x0, y0) = px(0);
    let (xi, yi) = px(5);
    let (xm, ym) = px(9);
    let (xr, yr) = px(13);
    let x1 = ((xi + xr) / 2.0 + xm) / 2.0;
    let y1 = ((yi + yr) / 2.0 + ym) / 2.0;
    let rotation = rotation_to_target((x0, y0), (x1, y1), PI / 2.0);
    let reverse = normalize_radians(-rotation);
    let (mut min_x, mut max_x, mut min_y, mut max_y) = (f32::MAX, f32::MIN, f32::MAX, f32::MIN);
    for &i in &PARTIAL {
        let (x, y) = px(i);
        min_x = min_x.min(x);
        max_x = max_x.max(x);
        min_y = min_y.min(y);
        max_y = max_y.max(y);
    }
    let (cx, cy) = ((max_x + min_x) / 2.0, (max_y + min_y) / 2.0);
    let (s, c) = reverse.sin_cos();
    let (mut pmin_x, mut pmax_x, mut pmin_y, mut pmax_y) = (f32::MAX, f32::MIN, f32::MAX, f32::MIN);
    for &i in &PARTIAL {
        let (x, y) = px(i);
        let (ox, oy) = (x - cx, y - cy);
        let (rx, ry) = (ox * c - oy * s, ox * s + oy * c);
        pmin_x = pmin_x.min(rx);
        pmax_x = pmax_x.max(rx);
        pmin_y = pmin_y.min(ry);
        pmax_y = pmax_y.max(ry);
    }
    let (pcx, pcy) = ((pmax_x + pmin_x) / 2.0, (pmax_y + pmin_y) / 2.0);
    let (s, c) = rotation.sin_cos();
    let center_x = pcx * c - pcy * s + cx;
    let center_y = pcx * s + pcy * c + cy;
    NormRect {
        x_center: center_x / iw,
        y_center: center_y / ih,
        width: (pmax_x - pmin_x) / iw,
        height: (pmax_y - pmin_y) / ih,
        rotation,
    }
}

/// Intersection over union of two axis-aligned boxes given as (xmin, ymin, xmax, ymax).
pub fn iou(a: [f32; 4], b: [f32; 4]) -> f32 {
    let ix = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let iy = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = ix * iy;
    if inter <= 0.0 {
        return 0.0;
    }
    let area = |r: [f32; 4]| (r[2] - r[0]) * (r[3] - r[1]);
    inter / (area(a) + area(b) - inter)
}

/// Axis-aligned bounds (normalised) of a rotated rect, for overlap tests between ROIs.
pub fn rect_bounds(r: &NormRect, image: ImageSize) -> [f32; 4] {
    let pts = r.corners_px(image);
    let (mut x0, mut y0, mut x1, mut y1) = (f32::MAX, f32::MAX, f32::MIN, f32::MIN);
    for (x, y) in pts {
        x0 = x0.min(x);
        y0 = y0.min(y);
        x1 = x1.max(x);
        y1 = y1.max(y);
    }
    [x0 / image.w(), y0 / image.h(), x1 / image.w(), y1 / image.h()]
}

#[cfg(test)]
mod tests {
    use super::*;

    const IMG: ImageSize = ImageSize {
        width: 640,
        height: 480,
    };

    #[test]
    fn radians_wrap_into_half_open_range() {
        assert!((normalize_radians(3.0 * PI) - (-PI)).abs() < 1e-5);
        assert!((normalize_radians(0.5) - 0.5).abs() < 1e-6);
        assert!((normalize_radians(-0.5 - 2.0 * PI) + 0.5).abs() < 1e-5);
    }

    #[test]
    fn upright_vector_needs_no_rotation() {
        // From (0, 10) up to (0, 0) in pixels, y down: already pointing at 90 degrees.
        assert!(rotation_to_target((0.0, 10.0), (0.0, 0.0), PI / 2.0).abs() < 1e-6);
        // Pointing right needs a quarter turn.
        assert!((rotation_to_target((0.0, 0.0), (10.0, 0.0), PI / 2.0) - PI / 2.0).abs() < 1e-6);
    }

    #[test]
    fn square_long_makes_the_rect_square_in_pixels() {
        let r = NormRect {
            x_center: 0.5,
            y_center: 0.5,
            width: 0.1,
            height: 0.2,
            rotation: 0.0,
        };
        let t = r.transform(&RectTransform::new(2.0, 0.0), IMG);
        assert!((t.width * 640.0 - t.height * 480.0).abs() < 1e-3);
        assert!((t.height * 480.0 - 2.0 * 96.0).abs() < 1e-3);
    }

    #[test]
    fn shift_follows_the_rotation() {
        let r = NormRect {
            x_center: 0.5,
            y_center: 0.5,
            width: 0.2,
            height: 0.2,
            rotation: PI / 2.0,
        };
        let t = r.transform(&RectTransform::new(1.0, -0.5), IMG);
        // A quarter turn clockwise moves "up" (negative y in the rect) to +x on screen.
        assert!(t.x_center > 0.5 && (t.y_center - 0.5).abs() < 1e-5);
    }

    #[test]
    fn projection_and_corners_agree() {
        // Square in pixels, as every ROI is (MediaPipe projects in normalised units, which is exact only then).
        let r = NormRect {
            x_center: 0.4,
            y_center: 0.6,
            width: 0.25,
            height: 160.0 / 480.0,
            rotation: 0.3,
        };
        let c = r.corners_px(IMG);
        // Corner 1 is the rect's top-left, i.e. (0, 0) of its unit square.
        let (x, y) = r.project(0.0, 0.0);
        assert!(
            (x * 640.0 - c[1].0).abs() < 0.05 && (y * 480.0 - c[1].1).abs() < 0.05,
            "{c:?} {x} {y}"
        );
        let (x, y) = r.project(1.0, 1.0);
        assert!((x * 640.0 - c[3].0).abs() < 0.05 && (y * 480.0 - c[3].1).abs() < 0.05);
    }

    #[test]
    fn letterbox_of_a_landscape_image() {
        let (padded, pad) = pad_roi(full_image(), IMG, 224, 224);
        assert!((padded.width * 640.0 - 640.0).abs() < 1e-3 && (padded.height * 480.0 - 640.0).abs() < 1e-3);
        assert!((pad[1] - 0.125).abs() < 1e-6 && pad[0] == 0.0);
        let (x, y) = remove_letterbox(0.5, 0.125, &pad);
        assert!((x - 0.5).abs() < 1e-6 && y.abs() < 1e-6);
    }

    #[test]
    fn iou_of_identical_and_disjoint_boxes() {
        assert!((iou([0.0, 0.0, 1.0, 1.0], [0.0, 0.0, 1.0, 1.0]) - 1.0).abs() < 1e-6);
        assert_eq!(iou([0.0, 0.0, 1.0, 1.0], [2.0, 2.0, 3.0, 3.0]), 0.0);
        assert!((iou([0.0, 0.0, 2.0, 1.0], [1.0, 0.0, 3.0, 1.0]) - 1.0 / 3.0).abs() < 1e-6);
    }
}
