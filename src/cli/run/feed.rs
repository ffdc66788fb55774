//! Where `diverlink run`'s frames come from: recorded keypoints, or (feature `video`) video turned into
//! keypoints as it plays.

use std::path::Path;
use std::time::{Duration, Instant};

#[cfg(feature = "video")]
use anyhow::Context;
use anyhow::bail;
use serde_json::json;

use diverlink::sdg11::Keypoints;
use diverlink::session::{Decided, DecisionSource, Step};

#[cfg(feature = "video")]
use super::describe;
use super::stop::Stop;
#[cfg(feature = "video")]
use super::video;
use super::Args;

/// What the run loop does next.
pub enum Next {
    /// A frame and its time in seconds.
    Frame(f64, diverlink::Frame),
    /// A live source gave no frame within the wait: time `t` passes without one.
    #[cfg_attr(not(feature = "video"), allow(dead_code))]
    Idle(f64),
    /// The source ended.
    End,
}

/// Where the run's frames come from: recorded keypoints, or video turned into keypoints as it plays.
pub enum Feed {
    Replay {
        frames: std::vec::IntoIter<diverlink::Frame>,
        fps: f64,
        next: usize,
    },
    #[cfg(feature = "video")]
    Video(video::VideoFeed),
}

impl Feed {
    /// The next frame and its time in seconds from the start. Recordings answer at once; a live source
    /// waits at most `wait` for its next frame.
    #[cfg_attr(not(feature = "video"), allow(unused_variables))]
    pub fn next(&mut self, wait: Duration) -> anyhow::Result<Next> {
        match self {
            Feed::Replay { frames, fps, next } => Ok(match frames.next() {
                Some(f) => {
                    *next += 1;
                    Next::Frame((*next - 1) as f64 / *fps, f)
                }
                None => Next::End,
            }),
            #[cfg(feature = "video")]
            Feed::Video(v) => v.next(wait),
        }
    }

    pub fn fps(&self) -> f64 {
        match self {
            Feed::Replay { fps, .. } => *fps,
            #[cfg(feature = "video")]
            Feed::Video(v) => v.fps(),
        }
    }

    /// The wall clock a live source's frames are stamped on (its times are seconds since then); None for
    /// recordings, whose times are their own.
    pub fn epoch(&self) -> Option<Instant> {
        match self {
            Feed::Replay { .. } => None,
            #[cfg(feature = "video")]
            Feed::Video(v) => v.epoch(),
        }
    }

    /// The live capture's counters, for the log's `end`.
    pub fn capture_stats(&self) -> Option<serde_json::Value> {
        match self {
            Feed::Replay { .. } => None,
            #[cfg(feature = "video")]
            Feed::Video(v) => v.capture_stats().and_then(|s| serde_json::to_value(s).ok()),
        }
    }

    /// After the step for `frame`: draw it into the annotated video, when there is one.
    #[cfg_attr(not(feature = "video"), allow(unused_variables))]
    pub fn after_step(
        &mut self,
        frame: &diverlink::Frame,
        step: &Step,
        last: Option<&Decided>,
    ) -> anyhow::Result<()> {
        match self {
            Feed::Replay { .. } => Ok(()),
            #[cfg(feature = "video")]
            Feed::Video(v) => v.annotate(frame, last, step.state, &describe(&step.command)),
        }
    }

    /// Close the annotated video; returns the frames written to it.
    pub fn finish(self) -> anyhow::Result<Option<u64>> {
        match self {
            Feed::Replay { .. } => Ok(None),
            #[cfg(feature = "video")]
            Feed::Video(v) => v.finish(),
        }
    }
}

impl Feed {
    /// Recorded keypoints, checked against the engine's layout; also the start line's details.
    pub fn replay(
        src: Keypoints,
        decider: &dyn DecisionSource,
        path: &Path,
    ) -> anyhow::Result<(Feed, serde_json::Value)> {
        let layout = src.frames.first().map(|f| f.layout());
        if let (Some(layout), Some(want)) = (layout, decider.layout().filter(|l| Some(*l) != layout)) {
            bail!(
                "--source {} holds {} keypoints but the model bundle expects {}",
                path.display(),
                layout.name(),
                want.name()
            );
        }
        let info = json!({
            "name": src.name,
            "frames": src.frames.len(),
            "fps": src.fps,
            "segments": src.segments,
        });
        let feed = Feed::Replay {
            frames: src.frames.into_iter(),
            fps: src.fps,
            next: 0,
        };
        Ok((feed, info))
    }
}

/// Is `--source` video? Errors when video is asked for and this build cannot do it, or when `--annotate`
/// has no images to draw on.
pub fn check_video_args(args: &Args) -> anyhow::Result<bool> {
    let video = is_video(&args.source);
    #[cfg(not(feature = "video"))]
    if video || args.annotate.is_some() {
        bail!(
            "{} needs video support, and this diverlink was built without it; rebuild with \
             `cargo build --features video`",
            if video {
                format!("--source {} (a video source)", args.source.display())
            } else {
                "--annotate".to_string()
            }
        );
    }
    if args.annotate.is_some() && !video {
        bail!(
            "--annotate needs a video --source (video file, camera, image folder or GStreamer pipeline); \
             {} is not one (keypoint recordings have no images to draw on)",
            args.source.display()
        );
    }
    Ok(video)
}

/// The video `--source`, or None when a signal came while it was opening.
#[cfg(feature = "video")]
pub fn open_video(
    args: &Args,
    decider: &dyn DecisionSource,
    stop: &Stop,
) -> anyhow::Result<Option<(Feed, serde_json::Value)>> {
    let spec = args
        .source
        .to_str()
        .with_context(|| format!("--source {}: not valid UTF-8", args.source.display()))?;
    // A decision file carries no layout: Holistic, as SDG11 and the paper.
    let layout = decider.layout().unwrap_or(diverlink::keypoints::Layout::Holistic);
    let Some(v) = video::VideoFeed::open(
        spec,
        layout,
        args.models.as_deref(),
        args.annotate.as_deref(),
        stop,
    )?
    else {
        return Ok(None);
    };
    if v.epoch().is_some() && args.speed != 1.0 {
        bail!(
            "--speed {} applies to recordings; {} is live and runs at its own pace",
            args.speed,
            v.describe()
        );
    }
    let info = json!({
        "name": v.describe(),
        "frames": v.frame_count(),
        "fps": v.fps(),
        "segments": [],
        "layout": layout.name(),
    });
    Ok(Some((Feed::Video(v), info)))
}

#[cfg(not(feature = "video"))]
pub fn open_video(
    _args: &Args,
    _decider: &dyn DecisionSource,
    _stop: &Stop,
) -> anyhow::Result<Option<(Feed, serde_json::Value)>> {
    bail!("video sources need `--features video`")
}

/// Video file extensions `--source` treats as video rather than keypoints.
const VIDEO_EXTENSIONS: [&str; 4] = ["mp4", "avi", "mkv", "mov"];
const IMAGE_EXTENSIONS: [&str; 6] = ["jpg", "jpeg", "png", "bmp", "tif", "tiff"];

fn has_extension(path: &Path, list: &[&str]) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| list.iter().any(|x| e.eq_ignore_ascii_case(x)))
}

/// Is `--source` a video source (video file, camera, GStreamer pipeline, image folder) rather than
/// keypoints? Decided without OpenCV, so that a build without video support can say so.
fn is_video(path: &Path) -> bool {
    let s = path.to_string_lossy();
    if s.starts_with("camera:") || s.starts_with("gst:") || s.contains(" ! ") || s.parse::<i32>().is_ok() {
        return true;
    }
    if path.is_dir() {
        let Ok(entries) = std::fs::read_dir(path) else {
            return false;
        };
        let files: Vec<_> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
        let npy = files.iter().any(|p| has_extension(p, &["npy"]));
        return !npy && files.iter().any(|p| has_extension(p, &IMAGE_EXTENSIONS));
    }
    has_extension(path, &VIDEO_EXTENSIONS)
}
