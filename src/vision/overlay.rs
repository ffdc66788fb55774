//! Annotated video output: skeleton, per-class probability bars, the fused decision and the mission
//! state drawn onto frames, and an MP4 writer.

use std::path::Path;

use opencv::core::{Mat, Point, Rect, Scalar, Size};
use opencv::imgproc::{self, FONT_HERSHEY_SIMPLEX, LINE_AA};
use opencv::prelude::*;
use opencv::videoio::VideoWriter;

use super::VisionError;
use crate::keypoints::{Frame, Part};

/// MediaPipe's pose connections without the face.
const POSE_EDGES: [(usize, usize); 23] = [
    (11, 12),
    (11, 13),
    (13, 15),
    (12, 14),
    (14, 16),
    (15, 17),
    (15, 19),
    (15, 21),
    (17, 19),
    (16, 18),
    (16, 20),
    (16, 22),
    (18, 20),
    (11, 23),
    (12, 24),
    (23, 24),
    (23, 25),
    (24, 26),
    (25, 27),
    (26, 28),
    (27, 29),
    (28, 30),
    (29, 31),
];
/// MediaPipe's hand connections.
const HAND_EDGES: [(usize, usize); 21] = [
    (0, 1),
    (1, 2),
    (2, 3),
    (3, 4),
    (0, 5),
    (5, 6),
    (6, 7),
    (7, 8),
    (5, 9),
    (9, 10),
    (10, 11),
    (11, 12),
    (9, 13),
    (13, 14),
    (14, 15),
    (15, 16),
    (13, 17),
    (0, 17),
    (17, 18),
    (18, 19),
    (19, 20),
];

// BGR colours.
const POSE_COLOR: Scalar = Scalar::new(245.0, 200.0, 80.0, 0.0);
const LEFT_COLOR: Scalar = Scalar::new(80.0, 220.0, 80.0, 0.0);
const RIGHT_COLOR: Scalar = Scalar::new(60.0, 120.0, 250.0, 0.0);
const TEXT_COLOR: Scalar = Scalar::new(255.0, 255.0, 255.0, 0.0);
const PANEL_COLOR: Scalar = Scalar::new(30.0, 30.0, 30.0, 0.0);
const BAR_COLOR: Scalar = Scalar::new(200.0, 160.0, 60.0, 0.0);
const BEST_COLOR: Scalar = Scalar::new(60.0, 200.0, 255.0, 0.0);

/// What to draw besides the skeleton. Every field is optional so that each stage of the chain can
/// annotate what it knows.
#[derive(Debug, Clone, Copy, Default)]
pub struct Annotation<'a> {
    /// The keypoints of this frame (normalised image coordinates).
    pub frame: Option<&'a Frame>,
    /// Class names and fused probabilities, drawn as bars (the highest highlighted).
    pub probabilities: &'a [(&'a str, f32)],
    /// The fused decision and its confidence.
    pub decision: Option<(&'a str, f32)>,
    /// The mission state machine's state name.
    pub mission_state: Option<&'a str>,
    /// A free status line (command sent, link state, FPS).
    pub status: Option<&'a str>,
}

fn to_px(img: &Mat, p: [f32; 3]) -> Point {
    Point::new(
        (p[0] * img.cols() as f32).round() as i32,
        (p[1] * img.rows() as f32).round() as i32,
    )
}

fn draw_part(
    img: &mut Mat,
    frame: &Frame,
    part: Part,
    edges: &[(usize, usize)],
    color: Scalar,
) -> Result<(), VisionError> {
    let Some(_) = frame.part(part) else { return Ok(()) };
    let n = part.landmarks();
    let pts: Vec<Option<Point>> = (0..n)
        .map(|i| frame.landmark(part, i).map(|p| to_px(img, p)))
        .collect();
    for &(a, b) in edges {
        if let (Some(Some(pa)), Some(Some(pb))) = (pts.get(a), pts.get(b)) {
            imgproc::line(img, *pa, *pb, color, 2, LINE_AA, 0)?;
        }
    }
    let first = if part == Part::Pose { 11 } else { 0 };
    for p in pts.iter().skip(first).flatten() {
        imgproc::circle(img, *p, 3, color, -1, LINE_AA, 0)?;
    }
    Ok(())
}

/// Draw the pose (body, no face) and both hands of `frame` onto `img` (BGR).
pub fn draw_skeleton(img: &mut Mat, frame: &Frame) -> Result<(), VisionError> {
    draw_part(img, frame, Part::Pose, &POSE_EDGES, POSE_COLOR)?;
    draw_part(img, frame, Part::LeftHand, &HAND_EDGES, LEFT_COLOR)?;
    draw_part(img, frame, Part::RightHand, &HAND_EDGES, RIGHT_COLOR)?;
    Ok(())
}

fn text(img: &mut Mat, s: &str, at: Point, scale: f64, color: Scalar) -> Result<(), VisionError> {
    imgproc::put_text(img, s, at, FONT_HERSHEY_SIMPLEX, scale, color, 1, LINE_AA, false)?;
    Ok(())
}

/// Draw everything in `a` onto `img` (BGR): skeleton, a probability panel on the left, the decision
/// and mission state along the top.
pub fn draw_annotation(img: &mut Mat, a: &Annotation) -> Result<(), VisionError> {
    if let Some(f) = a.frame {
        draw_skeleton(img, f)?;
    }
    let scale = (img.rows() as f64 / 720.0).clamp(0.35, 1.5);
    let row = (22.0 * scale / 0.6).round() as i32;
    let bar_w = (160.0 * scale / 0.6).round() as i32;
    let label_w = (110.0 * scale / 0.6).round() as i32;
    if !a.probabilities.is_empty() {
        let panel = Rect::new(
            0,
            0,
            label_w + bar_w + 60,
            row * (a.probabilities.len() as i32 + 1),
        );
        let mut roi = Mat::roi_mut(img, panel & Rect::new(0, 0, img.cols(), img.rows()))?;
        let mut dark = Mat::default();
        roi.convert_to(&mut dark, -1, 0.4, 0.0)?;
        dark.copy_to(&mut roi)?;
        let best = a
            .probabilities
            .iter()
            .enumerate()
            .max_by(|x, y| x.1.1.total_cmp(&y.1.1))
            .map(|(i, _)| i);
        for (i, (name, p)) in a.probabilities.iter().enumerate() {
            let y = row * (i as i32 + 1);
            let color = if Some(i) == best { BEST_COLOR } else { BAR_COLOR };
            text(img, name, Point::new(6, y - row / 4), scale, TEXT_COLOR)?;
            let w = (p.clamp(0.0, 1.0) * bar_w as f32).round() as i32;
            imgproc::rectangle(
                img,
                Rect::new(label_w, y - row + 6, w.max(1), row - 8),
                color,
                -1,
                LINE_AA,
                0,
            )?;
            text(
                img,
                &format!("{:.2}", p),
                Point::new(label_w + bar_w + 6, y - row / 4),
                scale,
                TEXT_COLOR,
            )?;
        }
    }
    let mut header = Vec::new();
    if let Some((g, c)) = a.decision {
        header.push(format!("decision: {g} ({c:.2})"));
    }
    if let Some(s) = a.mission_state {
        header.push(format!("mission: {s}"));
    }
    if let Some(s) = a.status {
        header.push(s.to_string());
    }
    let x = if a.probabilities.is_empty() {
        6
    } else {
        label_w + bar_w + 72
    };
    for (i, line) in header.iter().enumerate() {
        let y = row * (i as i32 + 1);
        imgproc::rectangle(
            img,
            Rect::new(x - 4, y - row + 4, (line.len() as i32) * row / 2 + 8, row),
            PANEL_COLOR,
            -1,
            LINE_AA,
            0,
        )?;
        text(img, line, Point::new(x, y - row / 4), scale * 1.1, TEXT_COLOR)?;
    }
    Ok(())
}

/// An MP4 (mp4v) writer for annotated frames.
pub struct AnnotatedWriter {
    writer: VideoWriter,
    size: Size,
    frames: u64,
}

impl AnnotatedWriter {
    /// Create `path` for frames of `width` x `height` at `fps`.
    pub fn create(path: &Path, fps: f64, width: i32, height: i32) -> Result<AnnotatedWriter, VisionError> {
        let err = |reason: String| VisionError::Write {
            path: path.to_path_buf(),
            reason,
        };
        let name = path
            .to_str()
            .ok_or_else(|| err("path is not valid UTF-8".into()))?;
        let fourcc = VideoWriter::fourcc('m', 'p', '4', 'v')?;
        let size = Size::new(width, height);
        let writer = VideoWriter::new(name, fourcc, if fps > 0.0 { fps } else { 30.0 }, size, true)?;
        if !writer.is_opened()? {
            return Err(err(
                "OpenCV could not open a video writer for it (codec mp4v)".into()
            ));
        }
        Ok(AnnotatedWriter {
            writer,
            size,
            frames: 0,
        })
    }

    /// Append one BGR frame; frames of another size are resized to the video's.
    pub fn write(&mut self, frame: &Mat) -> Result<(), VisionError> {
        if frame.cols() == self.size.width && frame.rows() == self.size.height {
            self.writer.write(frame)?;
        } else {
            let mut resized = Mat::default();
            imgproc::resize(frame, &mut resized, self.size, 0.0, 0.0, imgproc::INTER_LINEAR)?;
            self.writer.write(&resized)?;
        }
        self.frames += 1;
        Ok(())
    }

    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Flush and close the file.
    pub fn finish(mut self) -> Result<u64, VisionError> {
        self.writer.release()?;
        Ok(self.frames)
    }
}
