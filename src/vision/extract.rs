//! Batch keypoint extraction into the authors' SDG11 layout: `<out>/<CLASS>/<seq>/<frame>.npy`, one
//! float64 vector (225 or 126 values) per frame, sequences numbered from 1 per class.

use std::path::{Path, PathBuf};
use std::time::Instant;

use opencv::core::Mat;
use serde::Serialize;

use super::source::{FrameSource, SourceSpec};
use super::{Extraction, Hands, Holistic, Mode, PipelineOptions, VisionError, to_rgb};
use crate::gesture::Gesture;
use crate::keypoints::{Frame, Layout, Part};

/// Video file extensions taken from an input folder.
const VIDEO_EXTENSIONS: [&str; 6] = ["mp4", "avi", "mov", "mkv", "m4v", "webm"];
/// SDG11 file names: `{action}_{ENV}[-LOWVIZ|-LOWLIGHT]_{orientation}_{hash}`.
const ENVIRONMENTS: [&str; 5] = ["TANK", "AQUARIUM", "SEA", "SPRINGS", "REEF"];

/// Either extractor behind one interface, taking BGR frames as OpenCV reads them.
pub struct Extractor {
    pipeline: Pipeline,
    /// The RGB copy of the current frame, kept so that a stream converts without allocating.
    rgb: Mat,
}

enum Pipeline {
    Holistic(Box<Holistic>),
    Hands(Box<Hands>),
}

impl Extractor {
    pub fn new(mode: Mode, opts: PipelineOptions) -> Result<Extractor, VisionError> {
        let pipeline = match mode {
            Mode::Holistic => Pipeline::Holistic(Box::new(Holistic::new(opts)?)),
            Mode::Hands => Pipeline::Hands(Box::new(Hands::new(opts)?)),
        };
        Ok(Extractor {
            pipeline,
            rgb: Mat::default(),
        })
    }

    pub fn layout(&self) -> Layout {
        match self.pipeline {
            Pipeline::Holistic(_) => Layout::Holistic,
            Pipeline::Hands(_) => Layout::Hands,
        }
    }

    /// One BGR frame at time `t` seconds.
    pub fn process(&mut self, bgr: &Mat, t: f64) -> Result<Extraction, VisionError> {
        to_rgb(bgr, &mut self.rgb)?;
        match &mut self.pipeline {
            Pipeline::Holistic(h) => h.process_rgb(&self.rgb, t),
            Pipeline::Hands(h) => h.process_rgb(&self.rgb, t),
        }
    }

    /// Forget tracking between unrelated videos.
    pub fn reset(&mut self) {
        match &mut self.pipeline {
            Pipeline::Holistic(h) => h.reset(),
            Pipeline::Hands(h) => h.reset(),
        }
    }
}

/// What `diverlink extract` does.
#[derive(Debug, Clone)]
pub struct ExtractOptions {
    pub mode: Mode,
    pub pipeline: PipelineOptions,
    /// Where the videos are reported as they are extracted.
    pub progress: crate::progress::Progress,
}

/// One video's outcome.
#[derive(Debug, Clone, Serialize)]
pub struct VideoSummary {
    pub video: PathBuf,
    /// Clip folder relative to the output root (`ASCEND/3`), or "." for a single video.
    pub clip: String,
    pub frames: u64,
    /// Share of frames with each part detected (pose is 0 in Hands mode).
    pub pose: f64,
    pub left_hand: f64,
    pub right_hand: f64,
    pub seconds: f64,
}

/// What a batch extraction did.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ExtractReport {
    pub videos: Vec<VideoSummary>,
    /// Videos that could not be read, with the reason; they were skipped.
    pub skipped: Vec<(PathBuf, String)>,
    /// Files and folders ignored (not videos, or not a class name).
    pub ignored: Vec<String>,
    pub frames: u64,
    pub seconds: f64,
}

/// Write one frame as the authors do (the SDG11 writer: a 1-D float64 .npy of the layout vector).
pub fn write_frame_npy(path: &Path, frame: &Frame) -> Result<(), VisionError> {
    crate::sdg11::write_frame_npy(path, frame).map_err(|e| VisionError::Write {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })
}

/// Extract every frame of `video` into `out_dir/<frame>.npy` (frames numbered from 0).
pub fn extract_video(
    extractor: &mut Extractor,
    video: &Path,
    out_dir: &Path,
    mut on_frame: impl FnMut(u64),
) -> Result<VideoSummary, VisionError> {
    let start = Instant::now();
    let mut source = FrameSource::open(SourceSpec::File(video.to_path_buf()))?;
    extractor.reset();
    std::fs::create_dir_all(out_dir).map_err(|e| VisionError::Write {
        path: out_dir.to_path_buf(),
        reason: e.to_string(),
    })?;
    let mut bgr = Mat::default();
    let mut n = 0u64;
    let mut counts = [0u64; 3];
    while let Some(t) = source.read(&mut bgr)? {
        let ex = extractor.process(&bgr, t)?;
        for (c, part) in counts.iter_mut().zip(Part::ALL) {
            *c += ex.frame.is_present(part) as u64;
        }
        write_frame_npy(&out_dir.join(format!("{n}.npy")), &ex.frame)?;
        n += 1;
        on_frame(n);
    }
    if n == 0 {
        return Err(VisionError::Open {
            what: video.display().to_string(),
            reason: "no frame could be decoded (empty or corrupt video)".into(),
        });
    }
    let share = |c: u64| c as f64 / n as f64;
    Ok(VideoSummary {
        video: video.to_path_buf(),
        clip: ".".into(),
        frames: n,
        pose: share(counts[0]),
        left_hand: share(counts[1]),
        right_hand: share(counts[2]),
        seconds: start.elapsed().as_secs_f64(),
    })
}

fn is_video(p: &Path) -> bool {
    p.is_file()
        && p.extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| VIDEO_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
}

/// The class of an SDG11 video file name (`FOLLOW_ME_TANK-LOWVIZ_front_ab12.mp4` -> FollowMe).
pub fn class_from_file_name(stem: &str) -> Option<Gesture> {
    let tokens: Vec<&str> = stem.split('_').collect();
    (1..=tokens.len().min(3))
        .rev()
        .find_map(|k| Gesture::parse_name(&tokens[..k].join("_")))
}

/// The recording environment of an SDG11 file name (`TANK-LOWVIZ`), used as the split group.
fn environment_from_file_name(stem: &str) -> Option<String> {
    stem.split('_')
        .find(|t| ENVIRONMENTS.iter().any(|e| t.split('-').next() == Some(*e)))
        .map(str::to_string)
}

/// Extract a folder into the SDG11 layout. Videos are taken from class-named subfolders
/// (`<input>/<CLASS>/*.mp4`) and from SDG11-named files directly in `<input>`; a single video file as
/// `input` is written straight into `out`. Unreadable videos are skipped and reported.
pub fn extract_folder(input: &Path, out: &Path, opts: &ExtractOptions) -> Result<ExtractReport, VisionError> {
    let start = Instant::now();
    let mut extractor = Extractor::new(opts.mode, opts.pipeline.clone())?;
    let mut report = ExtractReport::default();
    let io_err = |p: &Path, e: std::io::Error| VisionError::Open {
        what: p.display().to_string(),
        reason: e.to_string(),
    };

    // (video, class, group)
    let mut jobs: Vec<(PathBuf, Option<Gesture>, String)> = Vec::new();
    if input.is_file() {
        jobs.push((input.to_path_buf(), None, String::new()));
    } else {
        let mut entries: Vec<PathBuf> = std::fs::read_dir(input)
            .map_err(|e| io_err(input, e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .collect();
        entries.sort();
        for path in entries {
            let name = path
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            if path.is_dir() {
                let Some(class) = Gesture::parse_name(&name) else {
                    report
                        .ignored
                        .push(format!("{name}/ (not a class name: {})", Gesture::known_names()));
                    continue;
                };
                let mut vids: Vec<PathBuf> = std::fs::read_dir(&path)
                    .map_err(|e| io_err(&path, e))?
                    .filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|p| is_video(p))
                    .collect();
                vids.sort();
                for v in vids {
                    let stem = v
                        .file_stem()
                        .map(|s| s.to_string_lossy().into_owned())
                        .unwrap_or_default();
                    let group = environment_from_file_name(&stem).unwrap_or_else(|| format!("{name}/{stem}"));
                    jobs.push((v, Some(class), group));
                }
            } else if is_video(&path) {
                let stem = path
                    .file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_default();
                match class_from_file_name(&stem) {
                    Some(class) => {
                        let group = environment_from_file_name(&stem).unwrap_or_else(|| stem.clone());
                        jobs.push((path, Some(class), group));
                    }
                    None => report
                        .ignored
                        .push(format!("{name} (no class name at the start of the file name)")),
                }
            }
        }
    }

    let bar = opts.progress.start("videos", jobs.len() as u64);
    let mut seq_per_class = [0usize; Gesture::ALL.len()];
    let mut manifest = String::from("clip,group\n");
    for (video, class, group) in jobs {
        let (dir, clip) = match class {
            Some(c) => {
                let seq = seq_per_class[c.index()] + 1;
                let clip = format!("{}/{seq}", c.name());
                (out.join(&clip), clip)
            }
            None => (out.to_path_buf(), ".".to_string()),
        };
        let name = video
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        bar.message(&name);
        match extract_video(&mut extractor, &video, &dir, |n| {
            if n % 10 == 0 {
                bar.message(&format!("{name}: {n} frames"));
            }
        }) {
            Ok(mut s) => {
                if let Some(c) = class {
                    seq_per_class[c.index()] += 1;
                    manifest.push_str(&format!("{clip},{}\n", group.replace(',', ";")));
                }
                s.clip = clip;
                report.frames += s.frames;
                report.videos.push(s);
            }
            // Output folders failing to write is fatal; a bad video is not.
            Err(e @ VisionError::Write { .. }) => return Err(e),
            Err(e) => {
                if class.is_some() {
                    // Drop the half-written clip folder so the layout only holds complete clips.
                    let _ = std::fs::remove_dir_all(&dir);
                }
                report.skipped.push((video.clone(), e.to_string()));
                bar.message(&format!("skipped {}: {e}", video.display()));
            }
        }
        bar.advance(1);
    }
    drop(bar);
    if !input.is_file() && !report.videos.is_empty() {
        let path = out.join("manifest.csv");
        std::fs::write(&path, manifest).map_err(|e| VisionError::Write {
            path,
            reason: e.to_string(),
        })?;
    }
    report.seconds = start.elapsed().as_secs_f64();
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sdg11_file_names_give_class_and_group() {
        assert_eq!(
            class_from_file_name("FOLLOW_ME_TANK-LOWVIZ_front_ab12"),
            Some(Gesture::FollowMe)
        );
        assert_eq!(class_from_file_name("ME_SEA_left_00ff"), Some(Gesture::Me));
        assert_eq!(class_from_file_name("BUDDY_UP_REEF_x_1"), Some(Gesture::BuddyUp));
        assert_eq!(class_from_file_name("holiday_video"), None);
        assert_eq!(
            environment_from_file_name("FOLLOW_ME_TANK-LOWVIZ_front_ab12").as_deref(),
            Some("TANK-LOWVIZ")
        );
        assert_eq!(environment_from_file_name("clip"), None);
    }
}
