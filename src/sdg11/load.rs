//! Walking an SDG11-layout tree, reading its clips in parallel and assembling the data set.

use std::path::Path;

use rayon::prelude::*;

use super::clip::{Job, RawClip, Source, join, list_dir, parse_number, read_clip};
use super::error::Sdg11Error;
use super::length::fit_length;
use super::{Clip, Dataset, LoadOptions, LoadReport, Rejected, manifest, stream};
use crate::gesture::Gesture;
use crate::keypoints::Layout;

/// Per-clip facts that the loaded [`Clip`] no longer shows (for `diverlink inspect`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ClipInfo {
    /// Frames in the source (highest frame number + 1, or rows of a (T, F) file).
    pub source_frames: usize,
    /// Missing frame files filled by carrying the previous frame forward.
    pub filled: usize,
}

/// A loaded tree plus, parallel to `dataset.clips`, what each clip looked like on disk.
#[derive(Debug, Clone)]
pub struct Loaded {
    pub dataset: Dataset,
    pub clips: Vec<ClipInfo>,
}

/// Load an SDG11-layout tree (see the module docs for the layout).
pub fn load(root: &Path, opts: &LoadOptions) -> Result<Dataset, Sdg11Error> {
    load_detailed(root, opts).map(|l| l.dataset)
}

/// Errors that lenient mode turns into rejections, and strict mode returns (the first one found).
struct Collector<'a> {
    opts: &'a LoadOptions,
    rejected: Vec<Rejected>,
}

impl Collector<'_> {
    fn defect(&mut self, err: Sdg11Error, skipped: &str) -> Result<(), Sdg11Error> {
        if !self.opts.lenient {
            return Err(err);
        }
        let mut reason = err.reason();
        if !skipped.is_empty() && skipped != err.path() {
            reason.push_str(&format!(" ({skipped} skipped)"));
        }
        self.rejected.push(Rejected {
            path: err.path().to_string(),
            reason,
        });
        Ok(())
    }
}

/// Load a tree, keeping per-clip source facts.
pub fn load_detailed(root: &Path, opts: &LoadOptions) -> Result<Loaded, Sdg11Error> {
    if !root.is_dir() {
        return Err(Sdg11Error::NotADirectory {
            path: root.display().to_string(),
        });
    }
    let mut col = Collector {
        opts,
        rejected: Vec::new(),
    };
    let mut report = LoadReport::default();
    let mut jobs = Vec::new();
    let mut manifest_path = None;
    let mut streams_dir = None;

    for (name, abs, is_dir) in list_dir(root, ".")? {
        if !is_dir {
            if name == "manifest.csv" {
                manifest_path = Some(abs);
            } else {
                report
                    .warnings
                    .push(format!("{name}: not a class folder, ignored"));
            }
            continue;
        }
        if name == "streams" {
            streams_dir = Some(abs);
            continue;
        }
        let Some(label) = Gesture::parse_name(&name) else {
            let err = Sdg11Error::UnknownClass {
                path: name.clone(),
                name: name.clone(),
            };
            if opts.skip_unknown_classes {
                report.warnings.push(format!("{err}; skipped"));
                continue;
            }
            return Err(err);
        };
        let before = jobs.len();
        for (seq_name, seq_abs, seq_is_dir) in list_dir(&abs, &name)? {
            let rel = join(&name, &seq_name);
            let (stem, source) = match (seq_is_dir, seq_name.strip_suffix(".npy")) {
                (true, _) => (seq_name.as_str(), Source::Frames),
                (false, Some(stem)) => (stem, Source::Array),
                (false, None) => (seq_name.as_str(), Source::Array),
            };
            match parse_number(stem).filter(|_| seq_is_dir || seq_name.ends_with(".npy")) {
                Some(seq) => jobs.push(Job {
                    label,
                    folder: name.clone(),
                    seq,
                    rel,
                    abs: seq_abs,
                    source,
                }),
                None => {
                    let err = Sdg11Error::BadSequence {
                        path: rel.clone(),
                        name: seq_name.clone(),
                    };
                    col.defect(err, "")?;
                }
            }
        }
        if jobs.len() == before {
            col.defect(Sdg11Error::EmptyClass { path: name.clone() }, "")?;
        }
    }

    jobs.sort_by(|a, b| {
        (a.label, &a.folder, a.seq, matches!(a.source, Source::Array)).cmp(&(
            b.label,
            &b.folder,
            b.seq,
            matches!(b.source, Source::Array),
        ))
    });
    let results: Vec<Result<RawClip, Sdg11Error>> = jobs.par_iter().map(|j| read_clip(j, opts)).collect();

    let mut raw = Vec::with_capacity(jobs.len());
    for (job, res) in jobs.iter().zip(results) {
        match res {
            Ok(clip) => raw.push((job, clip)),
            Err(e) => col.defect(e, &job.rel)?,
        }
    }

    // The tree's layout: the option, else the majority of clips (first clip breaks ties).
    let layout = match opts.layout {
        Some(l) => Some((l, "the layout option asks for it".to_string())),
        None => majority_layout(&raw),
    };

    let mut dataset_clips = Vec::with_capacity(raw.len());
    let mut infos = Vec::with_capacity(raw.len());
    for (job, clip) in raw {
        if let Some((l, because)) = &layout
            && clip.feature_size != l.len()
        {
            let err = Sdg11Error::MixedFeatureSize {
                path: clip.first_file.clone(),
                expected: l.len(),
                found: clip.feature_size,
                layout: l.name(),
                because: because.clone(),
            };
            col.defect(err, &job.rel)?;
            continue;
        }
        let n = clip.frames.len();
        let frames = match fit_length(clip.frames, opts.target_len, opts.length_policy) {
            Ok(f) => f,
            Err(found) => {
                let err = Sdg11Error::ClipTooShort {
                    path: job.rel.clone(),
                    found,
                    expected: opts.target_len,
                };
                col.defect(err, "")?;
                continue;
            }
        };
        if frames.len() != n {
            report.resized_clips += 1;
        }
        if clip.info.filled > 0 {
            report.filled_gaps += clip.info.filled;
            report.warnings.push(format!(
                "{}: {} missing frame file(s) filled from the previous frame",
                job.rel, clip.info.filled
            ));
        }
        dataset_clips.push(Clip {
            label: job.label,
            frames,
            path: job.rel.clone(),
            group: None,
        });
        infos.push(clip.info);
    }

    if let Some(path) = manifest_path {
        match manifest::read(&path, "manifest.csv") {
            Ok(groups) => manifest::assign(&groups, &mut dataset_clips, &mut report.warnings),
            Err(e) => col.defect(e, "the manifest")?,
        }
    }

    let mut recordings = Vec::new();
    let mut layout = layout;
    if let Some(dir) = streams_dir {
        for (rel, res) in stream::read_streams(&dir, &mut report.warnings)? {
            let rec = match res {
                Ok(r) => r,
                Err(e) => {
                    col.defect(e, &rel)?;
                    continue;
                }
            };
            let l = rec.frames.first().map(|f| f.layout());
            match (&layout, l) {
                (Some((want, because)), Some(got)) if *want != got => {
                    let err = Sdg11Error::MixedFeatureSize {
                        path: rel.clone(),
                        expected: want.len(),
                        found: got.len(),
                        layout: want.name(),
                        because: because.clone(),
                    };
                    col.defect(err, "")?;
                    continue;
                }
                (None, Some(got)) => layout = Some((got, format!("{rel} has {}", got.len()))),
                _ => {}
            }
            recordings.push(rec);
        }
    }

    if dataset_clips.is_empty() && recordings.is_empty() && col.rejected.is_empty() {
        return Err(Sdg11Error::NoData {
            path: root.display().to_string(),
        });
    }
    report.rejected = col.rejected;
    let layout = layout.map(|(l, _)| l).unwrap_or(Layout::Holistic);
    Ok(Loaded {
        dataset: Dataset {
            root: root.to_path_buf(),
            layout,
            clips: dataset_clips,
            recordings,
            report,
        },
        clips: infos,
    })
}

fn majority_layout(raw: &[(&Job, RawClip)]) -> Option<(Layout, String)> {
    let mut counts: Vec<(usize, usize, &str)> = Vec::new(); // (feature size, clips, first file)
    for (_, c) in raw {
        match counts.iter_mut().find(|(f, _, _)| *f == c.feature_size) {
            Some(entry) => entry.1 += 1,
            None => counts.push((c.feature_size, 1, &c.first_file)),
        }
    }
    // Stable max: the earliest feature size wins a tie.
    let best = counts.iter().rev().max_by_key(|(_, n, _)| *n)?;
    let layout = Layout::from_len(best.0)?;
    let because = format!(
        "{} of {} clips have {} values, e.g. {}",
        best.1,
        raw.len(),
        best.0,
        best.2
    );
    Some((layout, because))
}
