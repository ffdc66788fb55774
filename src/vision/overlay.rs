//! Annotated video output: skeleton, per-class probability bars, the fused decision and the mission
//! state drawn onto frames, laid out to fit the frame, and an MP4 writer.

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

/// The overlay's font, and the margin kept free at the frame's edges.
const FONT: i32 = FONT_HERSHEY_SIMPLEX;
const THICKNESS: i32 = 1;
const MARGIN: i32 = 6;
/// Padding of a text line's dark background.
const PAD: i32 = 3;
/// The smallest font scale the overlay uses; a line too long even at this scale is cut ("..").
pub const MIN_SCALE: f64 = 0.3;
/// The most of the frame's width the probability panel takes, so that the header fits beside it.
const PANEL_SHARE: f64 = 0.6;

/// One line of text as the overlay draws it.
#[derive(Debug, Clone, PartialEq)]
pub struct PlacedText {
    pub text: String,
    /// The bottom-left corner of the text (OpenCV's `org`).
    pub org: Point,
    pub scale: f64,
    /// Its size from `cv::getTextSize` at `scale`, and the baseline below `org`.
    pub size: Size,
    pub baseline: i32,
    /// A dark box drawn behind it (header lines).
    pub background: bool,
}

impl PlacedText {
    /// The pixels the text covers: from its cap height above `org` to its baseline below.
    pub fn bounds(&self) -> Rect {
        Rect::new(
            self.org.x,
            self.org.y - self.size.height,
            self.size.width,
            self.size.height + self.baseline,
        )
    }

    fn background_rect(&self) -> Rect {
        let b = self.bounds();
        Rect::new(b.x - PAD, b.y - PAD, b.width + 2 * PAD, b.height + 2 * PAD)
    }
}

/// Where everything of an [`Annotation`] goes on a frame of a given size.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct OverlayLayout {
    /// The probability panel (darkened), when there are probabilities and it fits.
    pub panel: Option<Rect>,
    /// Probability bars and whether each is the highest.
    pub bars: Vec<(Rect, bool)>,
    pub texts: Vec<PlacedText>,
}

fn text_size(s: &str, scale: f64) -> Result<(Size, i32), VisionError> {
    let mut baseline = 0;
    let size = imgproc::get_text_size(s, FONT, scale, THICKNESS, &mut baseline)?;
    Ok((size, baseline))
}

/// `s` at the largest scale from `start` down to [`MIN_SCALE`] at which it is at most `max_w` wide; cut
/// and ended with ".." when it is too wide even at the smallest scale (empty when nothing fits).
fn fit(s: &str, start: f64, max_w: i32) -> Result<(String, f64), VisionError> {
    let width = text_size(s, start)?.0.width;
    if width <= max_w {
        return Ok((s.to_string(), start));
    }
    // Width grows with the scale, up to the rounding of each glyph: start from the proportional scale.
    let mut scale =
        (start * f64::from(max_w.max(0)) / f64::from(width.max(1))).clamp(MIN_SCALE, start.max(MIN_SCALE));
    loop {
        if text_size(s, scale)?.0.width <= max_w {
            return Ok((s.to_string(), scale));
        }
        if scale <= MIN_SCALE {
            break;
        }
        scale = (scale * 0.95).max(MIN_SCALE);
    }
    let mut chars: Vec<char> = s.chars().collect();
    while chars.pop().is_some() {
        let cut = format!("{}..", chars.iter().collect::<String>());
        if text_size(&cut, MIN_SCALE)?.0.width <= max_w {
            return Ok((cut, MIN_SCALE));
        }
    }
    Ok((String::new(), MIN_SCALE))
}

fn placed(text: String, scale: f64, x: i32, top: i32, background: bool) -> Result<PlacedText, VisionError> {
    let (size, baseline) = text_size(&text, scale)?;
    Ok(PlacedText {
        text,
        org: Point::new(x, top + size.height),
        scale,
        size,
        baseline,
        background,
    })
}

/// The probability panel at `scale`: (panel width, row height, label column width, bar width).
fn panel_metrics(a: &Annotation, scale: f64) -> Result<(i32, i32, i32, i32), VisionError> {
    let mut label_w = 0;
    for (name, _) in a.probabilities {
        label_w = label_w.max(text_size(name, scale)?.0.width);
    }
    let value_w = text_size("0.00", scale)?.0.width;
    let row = (22.0 * scale / 0.6).round() as i32;
    let bar_w = (120.0 * scale / 0.6).round() as i32;
    Ok((
        MARGIN + label_w + 6 + bar_w + 6 + value_w + MARGIN,
        row,
        label_w,
        bar_w,
    ))
}

/// Lay out `a` on a `width` x `height` frame. Every text stays inside the frame: the panel shrinks to
/// at most [`PANEL_SHARE`] of the width (and is left out when even the smallest scale is too wide),
/// header lines go beside the panel when they fit there at a readable size and below it otherwise,
/// the status line runs along the bottom, and each line is scaled down to its room, then cut.
pub fn layout(a: &Annotation, width: i32, height: i32) -> Result<OverlayLayout, VisionError> {
    let mut out = OverlayLayout::default();
    let scale = (f64::from(height) / 720.0).clamp(0.35, 1.5);
    let mut below = MARGIN;
    if !a.probabilities.is_empty() {
        let room = (f64::from(width) * PANEL_SHARE) as i32;
        let mut ps = scale;
        let mut m = panel_metrics(a, ps)?;
        while m.0 > room && ps > MIN_SCALE {
            ps = (ps * 0.9).max(MIN_SCALE);
            m = panel_metrics(a, ps)?;
        }
        let (panel_w, row, label_w, bar_w) = m;
        let panel_h = row * a.probabilities.len() as i32 + 2 * PAD;
        if panel_w <= room && panel_h + MARGIN <= height / 2 {
            out.panel = Some(Rect::new(0, 0, panel_w, panel_h));
            let best = a
                .probabilities
                .iter()
                .enumerate()
                .max_by(|x, y| x.1.1.total_cmp(&y.1.1))
                .map(|(i, _)| i);
            for (i, (name, p)) in a.probabilities.iter().enumerate() {
                let top = PAD + row * i as i32;
                let t = placed(name.to_string(), ps, MARGIN, top + 2, false)?;
                let bar_x = MARGIN + label_w + 6;
                let w = (p.clamp(0.0, 1.0) * bar_w as f32).round() as i32;
                out.bars
                    .push((Rect::new(bar_x, top + 3, w.max(1), row - 6), Some(i) == best));
                let v = placed(format!("{p:.2}"), ps, bar_x + bar_w + 6, top + 2, false)?;
                out.texts.push(t);
                out.texts.push(v);
            }
            below = panel_h + MARGIN;
        }
    }
    let mut header = Vec::new();
    if let Some((g, c)) = a.decision {
        header.push(format!("decision: {g} ({c:.2})"));
    }
    if let Some(s) = a.mission_state {
        header.push(format!("mission: {s}"));
    }
    let hs = scale * 1.1;
    let line_h = |t: &PlacedText| t.size.height + t.baseline + 2 * PAD + 2;
    // Beside the panel while the lines fit there at 80 % of the header size; then below it, full width.
    let mut beside = out.panel.map(|p| (p.x + p.width + MARGIN + PAD, MARGIN));
    let mut top = below;
    for line in header {
        if let Some((x, y)) = beside {
            let (text, s) = fit(&line, hs, width - x - MARGIN - PAD)?;
            if s >= hs * 0.8 && text == line {
                let t = placed(text, s, x, y + PAD, true)?;
                beside = Some((x, y + line_h(&t)));
                out.texts.push(t);
                continue;
            }
            beside = None;
        }
        let x = MARGIN + PAD;
        let (text, s) = fit(&line, hs, width - x - MARGIN - PAD)?;
        let t = placed(text, s, x, top + PAD, true)?;
        top += line_h(&t);
        out.texts.push(t);
    }
    if let Some(status) = a.status {
        let x = MARGIN + PAD;
        let (text, s) = fit(status, hs, width - x - MARGIN - PAD)?;
        let (size, baseline) = text_size(&text, s)?;
        out.texts.push(PlacedText {
            text,
            org: Point::new(x, height - MARGIN - PAD - baseline),
            scale: s,
            size,
            baseline,
            background: true,
        });
    }
    Ok(out)
}

/// Draw everything in `a` onto `img` (BGR): skeleton, a probability panel at the top left, the decision
/// and mission state beside or below it, the status line along the bottom; see [`layout`].
pub fn draw_annotation(img: &mut Mat, a: &Annotation) -> Result<(), VisionError> {
    if let Some(f) = a.frame {
        draw_skeleton(img, f)?;
    }
    let frame = Rect::new(0, 0, img.cols(), img.rows());
    let l = layout(a, img.cols(), img.rows())?;
    if let Some(panel) = l.panel {
        let mut roi = Mat::roi_mut(img, panel & frame)?;
        let mut dark = Mat::default();
        roi.convert_to(&mut dark, -1, 0.4, 0.0)?;
        dark.copy_to(&mut roi)?;
    }
    for (bar, best) in &l.bars {
        let color = if *best { BEST_COLOR } else { BAR_COLOR };
        imgproc::rectangle(img, *bar, color, -1, LINE_AA, 0)?;
    }
    for t in &l.texts {
        if t.background {
            imgproc::rectangle(img, t.background_rect() & frame, PANEL_COLOR, -1, LINE_AA, 0)?;
        }
        imgproc::put_text(
            img, &t.text, t.org, FONT, t.scale, TEXT_COLOR, THICKNESS, LINE_AA, false,
        )?;
    }
    Ok(())
}

/// An opened OpenCV writer of a fixed frame size that counts what it is handed: frames of another size
/// are resized to it. Behind both the annotated file and the RTP stream (`stream_out`).
pub(super) struct SizedWriter {
    writer: VideoWriter,
    size: Size,
    frames: u64,
}

impl SizedWriter {
    pub(super) fn new(writer: VideoWriter, size: Size) -> SizedWriter {
        SizedWriter {
            writer,
            size,
            frames: 0,
        }
    }

    pub(super) fn write(&mut self, frame: &Mat) -> Result<(), VisionError> {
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

    pub(super) fn frames(&self) -> u64 {
        self.frames
    }

    pub(super) fn finish(mut self) -> Result<u64, VisionError> {
        self.writer.release()?;
        Ok(self.frames)
    }
}

/// An MP4 (mp4v) writer for annotated frames.
pub struct AnnotatedWriter {
    sink: SizedWriter,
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
            sink: SizedWriter::new(writer, size),
        })
    }

    /// Append one BGR frame; frames of another size are resized to the video's.
    pub fn write(&mut self, frame: &Mat) -> Result<(), VisionError> {
        self.sink.write(frame)
    }

    pub fn frames(&self) -> u64 {
        self.sink.frames()
    }

    /// Flush and close the file.
    pub fn finish(self) -> Result<u64, VisionError> {
        self.sink.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The longest texts the run draws: its votes, decision, every mission state and a full wrench.
    fn longest<'a>(probabilities: &'a [(&'a str, f32)], state: &'a str, status: &'a str) -> Annotation<'a> {
        Annotation {
            frame: None,
            probabilities,
            decision: Some(("FOLLOW_ME", 0.99)),
            mission_state: Some(state),
            status: Some(status),
        }
    }

    const STATES: [&str; 10] = [
        "Idle",
        "Search",
        "Approach",
        "Engaged.Awaiting",
        "Engaged.Confirming",
        "Engaged.Executing",
        "Following",
        "LostHold",
        "Stopped",
        "Failsafe",
    ];
    const STATUS: &str = "surge -0.30 sway -0.30 heave -0.30 yaw -0.30";

    #[test]
    fn every_text_stays_inside_the_frame_at_640x480_and_smaller() {
        let votes = [("ST-TR FOLLOW_ME", 0.97), ("MLP BUDDY_UP", 0.42)];
        for (w, h) in [(640, 480), (480, 360), (320, 240), (160, 120), (1280, 720)] {
            for state in STATES {
                for probabilities in [&votes[..], &[]] {
                    let a = longest(probabilities, state, STATUS);
                    let l = layout(&a, w, h).expect("layout");
                    let frame = Rect::new(0, 0, w, h);
                    for t in &l.texts {
                        // The width OpenCV itself gives for the drawn string at the drawn scale.
                        let mut base = 0;
                        let drawn = imgproc::get_text_size(&t.text, FONT, t.scale, THICKNESS, &mut base)
                            .expect("text size");
                        assert_eq!(drawn, t.size, "{t:?}");
                        let b = t.bounds();
                        assert!(
                            b.x >= 0 && b.y >= 0 && b.x + b.width <= w && b.y + b.height <= h,
                            "{w}x{h}, {state}: {:?} at {b:?} leaves the frame {frame:?}",
                            t.text
                        );
                        assert!(t.scale >= MIN_SCALE, "{t:?}");
                    }
                    if let Some(p) = l.panel {
                        assert_eq!(p & frame, p, "{w}x{h}: panel {p:?}");
                    }
                    for (bar, _) in &l.bars {
                        assert_eq!(*bar & frame, *bar, "{w}x{h}: bar {bar:?}");
                    }
                    let mission = l
                        .texts
                        .iter()
                        .find(|t| t.text.starts_with("mission: "))
                        .unwrap_or_else(|| panic!("{w}x{h}: no mission line"));
                    if w >= 320 {
                        // Room enough for the whole state name at a readable size.
                        assert_eq!(mission.text, format!("mission: {state}"), "{w}x{h}");
                    }
                }
            }
        }
    }

    #[test]
    fn header_lines_do_not_overlap_one_another_or_the_panel() {
        let votes = [("ST-TR FOLLOW_ME", 0.97), ("MLP BUDDY_UP", 0.42)];
        let a = longest(&votes, "Engaged.Confirming", STATUS);
        let l = layout(&a, 640, 480).expect("layout");
        let boxes: Vec<Rect> = l
            .texts
            .iter()
            .filter(|t| t.background)
            .map(PlacedText::background_rect)
            .collect();
        assert_eq!(boxes.len(), 3, "{l:?}");
        for (i, x) in boxes.iter().enumerate() {
            let panel = l.panel.expect("a panel at 640x480");
            assert!((*x & panel).area() == 0, "{x:?} overlaps the panel {panel:?}");
            for y in &boxes[i + 1..] {
                assert!((*x & *y).area() == 0, "{x:?} overlaps {y:?}");
            }
        }
    }

    #[test]
    fn a_line_too_long_for_any_scale_is_cut() {
        let (text, scale) = fit("mission: Engaged.Confirming", 1.0, 40).expect("fit");
        assert_eq!(scale, MIN_SCALE);
        assert!(text.ends_with("..") && text.len() < 20, "{text}");
        assert!(text_size(&text, scale).expect("size").0.width <= 40);
        assert_eq!(fit("x", 1.0, 0).expect("fit").0, "");
    }
}
