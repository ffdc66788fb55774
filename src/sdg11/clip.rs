//! Reading one clip from its files: a folder of per-frame files or one (T, F) array.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use super::LoadOptions;
use super::error::Sdg11Error;
use super::length::fill_gaps;
use super::load::ClipInfo;
use super::npy::{HeaderCache, read_npy, read_npy_cached};
use crate::gesture::Gesture;
use crate::keypoints::{Frame, Layout};

#[derive(Debug)]
pub(super) enum Source {
    /// `<CLASS>/<seq>/` with one file per frame.
    Frames,
    /// `<CLASS>/<seq>.npy` of shape (T, F).
    Array,
}

#[derive(Debug)]
pub(super) struct Job {
    pub label: Gesture,
    pub folder: String,
    pub seq: u64,
    pub rel: String,
    pub abs: PathBuf,
    pub source: Source,
}

pub(super) struct RawClip {
    pub frames: Vec<Frame>,
    pub feature_size: usize,
    /// The file the feature size was read from, for error messages.
    pub first_file: String,
    pub info: ClipInfo,
}

pub(super) fn is_hidden(name: &str) -> bool {
    name.starts_with('.')
}

/// Directory entries as (name, path, is_dir), sorted by name, hidden ones left out.
pub(super) fn list_dir(abs: &Path, rel: &str) -> Result<Vec<(String, PathBuf, bool)>, Sdg11Error> {
    let io = |source| Sdg11Error::Io {
        path: rel.to_string(),
        source,
    };
    let mut out = Vec::new();
    for entry in std::fs::read_dir(abs).map_err(io)? {
        let entry = entry.map_err(io)?;
        let path = entry.path();
        let name = entry.file_name().to_string_lossy().into_owned();
        if is_hidden(&name) {
            continue;
        }
        // Follow symlinks, as a tree assembled from links is still a tree.
        let is_dir = path.is_dir();
        out.push((name, path, is_dir));
    }
    out.sort_by(|a, b| a.0.cmp(&b.0));
    Ok(out)
}

pub(super) fn join(rel: &str, name: &str) -> String {
    if rel.is_empty() || rel == "." {
        name.to_string()
    } else {
        format!("{rel}/{name}")
    }
}

/// A sequence or frame number: decimal digits only (so `1e3`, `-1`, `+2` are not numbers).
pub(super) fn parse_number(s: &str) -> Option<u64> {
    (!s.is_empty() && s.bytes().all(|b| b.is_ascii_digit()))
        .then(|| s.parse().ok())
        .flatten()
}

pub(super) fn read_clip(job: &Job, opts: &LoadOptions) -> Result<RawClip, Sdg11Error> {
    let clip = match job.source {
        Source::Frames => read_frame_folder(job)?,
        Source::Array => read_clip_array(job)?,
    };
    if let Some(l) = opts.layout
        && clip.feature_size != l.len()
    {
        return Err(Sdg11Error::MixedFeatureSize {
            path: clip.first_file,
            expected: l.len(),
            found: clip.feature_size,
            layout: l.name(),
            because: "the layout option asks for it".into(),
        });
    }
    Ok(clip)
}

fn feature_size_ok(f: usize) -> bool {
    Layout::from_len(f).is_some()
}

fn read_frame_folder(job: &Job) -> Result<RawClip, Sdg11Error> {
    let mut files: HashMap<u64, (String, PathBuf)> = HashMap::new();
    for (name, abs, is_dir) in list_dir(&job.abs, &job.rel)? {
        let rel = join(&job.rel, &name);
        let number = (!is_dir)
            .then(|| name.strip_suffix(".npy").and_then(parse_number))
            .flatten();
        let Some(n) = number else {
            return Err(Sdg11Error::BadFrameName { path: rel, name });
        };
        if let Some((first, _)) = files.get(&n) {
            return Err(Sdg11Error::DuplicateFrame {
                path: job.rel.clone(),
                frame: n as usize,
                first: first.clone(),
                second: name,
            });
        }
        files.insert(n, (name, abs));
    }
    let Some(&max) = files.keys().max() else {
        return Err(Sdg11Error::EmptyClip {
            path: job.rel.clone(),
        });
    };
    // A frame number far beyond the clip would make us allocate for it; real clips are a few seconds.
    const MAX_FRAMES: u64 = 100_000;
    if max >= MAX_FRAMES {
        let name = files[&max].0.clone();
        return Err(Sdg11Error::BadFrameName {
            path: join(&job.rel, &name),
            name,
        });
    }
    let mut slots: Vec<Option<Frame>> = vec![None; max as usize + 1];
    let mut feature: Option<(usize, String)> = None;
    let mut cache = HeaderCache::default();
    let mut numbers: Vec<u64> = files.keys().copied().collect();
    numbers.sort_unstable();
    for n in numbers {
        let (name, abs) = &files[&n];
        let rel = join(&job.rel, name);
        let arr = read_npy_cached(abs, &rel, &mut cache)?;
        let f = match arr.shape.as_slice() {
            [f] | [1, f] if feature_size_ok(*f) => *f,
            _ => {
                return Err(Sdg11Error::Shape {
                    path: rel,
                    found: arr.shape.iter().map(|d| *d as u64).collect(),
                    expected: "one frame: (225,) holistic or (126,) hands".into(),
                });
            }
        };
        match &feature {
            None => feature = Some((f, rel.clone())),
            Some((want, first)) if *want != f => {
                return Err(Sdg11Error::MixedFeatureSize {
                    path: rel,
                    expected: *want,
                    found: f,
                    layout: Layout::from_len(*want).map(|l| l.name()).unwrap_or("?"),
                    because: format!("the clip's first frame {first} has {want}"),
                });
            }
            Some(_) => {}
        }
        let frame = Frame::from_values(&arr.data).map_err(|source| Sdg11Error::Frame {
            path: rel,
            row: None,
            source,
        })?;
        slots[n as usize] = Some(frame);
    }
    let source_frames = slots.len();
    let (feature_size, first_file) = feature.expect("at least one frame file was read");
    let (frames, filled) = fill_gaps(slots).expect("at least one frame present");
    Ok(RawClip {
        frames,
        feature_size,
        first_file,
        info: ClipInfo {
            source_frames,
            filled,
        },
    })
}

fn read_clip_array(job: &Job) -> Result<RawClip, Sdg11Error> {
    let arr = read_npy(&job.abs, &job.rel)?;
    let (t, f) = match arr.shape.as_slice() {
        [t, f] if *t > 0 && feature_size_ok(*f) => (*t, *f),
        _ => {
            return Err(Sdg11Error::Shape {
                path: job.rel.clone(),
                found: arr.shape.iter().map(|d| *d as u64).collect(),
                expected: "one clip: (T, 225) holistic or (T, 126) hands with T >= 1".into(),
            });
        }
    };
    let frames = frames_from_rows(&arr.data, f, &job.rel)?;
    Ok(RawClip {
        frames,
        feature_size: f,
        first_file: job.rel.clone(),
        info: ClipInfo {
            source_frames: t,
            filled: 0,
        },
    })
}

/// Rows of a (T, F) array as frames; errors name the row.
pub(super) fn frames_from_rows(data: &[f64], f: usize, rel: &str) -> Result<Vec<Frame>, Sdg11Error> {
    data.chunks_exact(f)
        .enumerate()
        .map(|(row, v)| {
            Frame::from_values(v).map_err(|source| Sdg11Error::Frame {
                path: rel.to_string(),
                row: Some(row),
                source,
            })
        })
        .collect()
}
