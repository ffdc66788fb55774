//! What `diverlink inspect` reports about a loaded tree: clips and frames per class, detection coverage,
//! filled gaps, rejections, streams. Serialisable as the `--json` output.

use std::collections::BTreeMap;

use serde::Serialize;

use super::{Loaded, Rejected};
use crate::gesture::Gesture;
use crate::keypoints::Coverage;

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Range {
    pub min: usize,
    pub max: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ClassSummary {
    pub clips: usize,
    /// Frames after length handling.
    pub frames: usize,
    /// Frames per clip in the source files, before length handling.
    pub source_frames_per_clip: Range,
    pub filled_gaps: usize,
    /// Share of frames in which each part was detected.
    pub coverage: Coverage,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StreamSummary {
    pub name: String,
    pub frames: usize,
    pub seconds: f64,
    pub segments: usize,
    /// Gesture segments (label other than NONE).
    pub gestures: usize,
    pub coverage: Coverage,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    pub root: String,
    pub layout: String,
    pub feature_size: usize,
    pub clips: usize,
    pub frames_per_clip: Option<Range>,
    /// Keyed by canonical class name.
    pub classes: BTreeMap<String, ClassSummary>,
    /// Coverage over every clip frame.
    pub coverage: Coverage,
    pub filled_gaps: usize,
    pub resized_clips: usize,
    /// Clips with a manifest group.
    pub grouped_clips: usize,
    pub groups: usize,
    pub rejected: Vec<Rejected>,
    pub warnings: Vec<String>,
    pub streams: Vec<StreamSummary>,
}

fn range(it: impl Iterator<Item = usize> + Clone) -> Option<Range> {
    Some(Range {
        min: it.clone().min()?,
        max: it.max()?,
    })
}

impl Summary {
    pub fn of(loaded: &Loaded) -> Summary {
        let ds = &loaded.dataset;
        let mut classes = BTreeMap::new();
        for g in Gesture::ALL {
            let idx: Vec<usize> = (0..ds.clips.len()).filter(|i| ds.clips[*i].label == g).collect();
            if idx.is_empty() {
                continue;
            }
            let frames = idx.iter().flat_map(|i| ds.clips[*i].frames.iter());
            let source = range(idx.iter().map(|i| loaded.clips[*i].source_frames)).expect("non-empty");
            classes.insert(
                g.name().to_string(),
                ClassSummary {
                    clips: idx.len(),
                    frames: idx.iter().map(|i| ds.clips[*i].frames.len()).sum(),
                    source_frames_per_clip: source,
                    filled_gaps: idx.iter().map(|i| loaded.clips[*i].filled).sum(),
                    coverage: Coverage::of(frames),
                },
            );
        }
        let mut groups: Vec<&str> = ds.clips.iter().filter_map(|c| c.group.as_deref()).collect();
        let grouped_clips = groups.len();
        groups.sort_unstable();
        groups.dedup();
        Summary {
            root: ds.root.display().to_string(),
            layout: ds.layout.name().to_string(),
            feature_size: ds.layout.len(),
            clips: ds.clips.len(),
            frames_per_clip: range(ds.clips.iter().map(|c| c.frames.len())),
            classes,
            coverage: Coverage::of(ds.clips.iter().flat_map(|c| c.frames.iter())),
            filled_gaps: ds.report.filled_gaps,
            resized_clips: ds.report.resized_clips,
            grouped_clips,
            groups: groups.len(),
            rejected: ds.report.rejected.clone(),
            warnings: ds.report.warnings.clone(),
            streams: ds
                .recordings
                .iter()
                .map(|r| StreamSummary {
                    name: r.name.clone(),
                    frames: r.frames.len(),
                    seconds: r.frames.len() as f64 / r.fps,
                    segments: r.segments.len(),
                    gestures: r.segments.iter().filter(|s| s.label != Gesture::None).count(),
                    coverage: Coverage::of(&r.frames),
                })
                .collect(),
        }
    }
}
