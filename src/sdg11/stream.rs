//! Continuous recordings in `streams/`: `<name>.npy` of shape (N, F) with `<name>.csv` holding the
//! ground-truth segments `start_frame,end_frame,label` (end exclusive; label a class name or NONE).

use std::path::{Path, PathBuf};

use super::clip::frames_from_rows;
use super::error::Sdg11Error;
use super::npy::read_npy;
use super::{Recording, STREAM_FPS, Segment};
use crate::gesture::Gesture;
use crate::keypoints::Layout;

/// Read one recording; errors name the files as given (callers pass paths relative to their root
/// when they have one).
pub fn read_recording(npy: &Path, csv: &Path) -> Result<Recording, Sdg11Error> {
    read_recording_as(npy, &npy.display().to_string(), csv, &csv.display().to_string())
}

pub(super) fn read_recording_as(
    npy: &Path,
    npy_rel: &str,
    csv: &Path,
    csv_rel: &str,
) -> Result<Recording, Sdg11Error> {
    let arr = read_npy(npy, npy_rel)?;
    let f = match arr.shape.as_slice() {
        [n, f] if *n > 0 && Layout::from_len(*f).is_some() => *f,
        _ => {
            return Err(Sdg11Error::Shape {
                path: npy_rel.to_string(),
                found: arr.shape.iter().map(|d| *d as u64).collect(),
                expected: "a recording: (N, 225) holistic or (N, 126) hands with N >= 1".into(),
            });
        }
    };
    let frames = frames_from_rows(&arr.data, f, npy_rel)?;
    let segments = read_segments(csv, csv_rel, frames.len())?;
    let name = npy
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    Ok(Recording {
        name,
        frames,
        fps: STREAM_FPS,
        segments,
    })
}

/// Parse and check ground-truth segments against a recording of `n_frames` frames: each `start < end
/// <= n_frames`, sorted, not overlapping.
pub(super) fn read_segments(csv: &Path, rel: &str, n_frames: usize) -> Result<Vec<Segment>, Sdg11Error> {
    let err = |line: u64, reason: String| Sdg11Error::Csv {
        path: rel.to_string(),
        line,
        reason,
    };
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_path(csv)
        .map_err(|e| match e.into_kind() {
            csv::ErrorKind::Io(source) => Sdg11Error::Io {
                path: rel.to_string(),
                source,
            },
            other => err(0, format!("{other:?}")),
        })?;
    let headers = reader.headers().map_err(|e| err(1, e.to_string()))?.clone();
    if headers.iter().collect::<Vec<_>>() != ["start_frame", "end_frame", "label"] {
        return Err(err(
            1,
            format!(
                "header {:?}; expected `start_frame,end_frame,label`",
                headers.iter().collect::<Vec<_>>()
            ),
        ));
    }
    let mut out: Vec<Segment> = Vec::new();
    for (i, rec) in reader.records().enumerate() {
        let line = i as u64 + 2;
        let rec = rec.map_err(|e| err(line, e.to_string()))?;
        let num = |k: usize, what: &str| -> Result<usize, Sdg11Error> {
            let s = rec.get(k).unwrap_or("");
            s.parse::<usize>()
                .map_err(|_| err(line, format!("{what} {s:?} is not a frame number")))
        };
        let (start, end) = (num(0, "start_frame")?, num(1, "end_frame")?);
        let label_s = rec.get(2).unwrap_or("");
        let label = Gesture::parse_name(label_s).ok_or_else(|| {
            err(
                line,
                format!(
                    "label {label_s:?} is not a class; known names: {}",
                    Gesture::known_names()
                ),
            )
        })?;
        if start >= end {
            return Err(err(
                line,
                format!("start_frame {start} must be below end_frame {end} (end is exclusive)"),
            ));
        }
        if end > n_frames {
            return Err(err(
                line,
                format!("end_frame {end} is past the recording's {n_frames} frames"),
            ));
        }
        if let Some(prev) = out.last()
            && start < prev.end
        {
            return Err(err(
                line,
                format!(
                    "segment {start}..{end} overlaps or precedes {}..{}; segments must be sorted",
                    prev.start, prev.end
                ),
            ));
        }
        out.push(Segment { start, end, label });
    }
    Ok(out)
}

/// One recording under `streams/`: its path relative to the root, and what reading it gave.
pub(super) type StreamRead = (String, Result<Recording, Sdg11Error>);

/// Every recording under `streams/` as (relative path, result), sorted by name. A `.csv` without its
/// `.npy` is noted in `warnings`.
pub(super) fn read_streams(dir: &Path, warnings: &mut Vec<String>) -> Result<Vec<StreamRead>, Sdg11Error> {
    let io = |source| Sdg11Error::Io {
        path: "streams".into(),
        source,
    };
    let mut names: Vec<(String, PathBuf)> = Vec::new();
    let mut csvs = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let entry = entry.map_err(io)?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') {
            continue;
        }
        if let Some(stem) = name.strip_suffix(".npy") {
            names.push((stem.to_string(), entry.path()));
        } else if let Some(stem) = name.strip_suffix(".csv") {
            csvs.push(stem.to_string());
        } else {
            warnings.push(format!(
                "streams/{name}: not a recording (.npy) or segments (.csv), ignored"
            ));
        }
    }
    names.sort();
    csvs.sort();
    for c in &csvs {
        if !names.iter().any(|(n, _)| n == c) {
            warnings.push(format!("streams/{c}.csv: no streams/{c}.npy beside it, ignored"));
        }
    }
    Ok(names
        .into_iter()
        .map(|(stem, npy)| {
            let rel = format!("streams/{stem}.npy");
            let csv_rel = format!("streams/{stem}.csv");
            let csv = npy.with_extension("csv");
            let res = if csv.is_file() {
                read_recording_as(&npy, &rel, &csv, &csv_rel)
            } else {
                Err(Sdg11Error::MissingCsv {
                    path: rel.clone(),
                    expected: csv_rel,
                })
            };
            (rel, res)
        })
        .collect())
}
