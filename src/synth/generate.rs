//! Writing a whole synthetic set to disk in the authors' layout, both extractor variants.

use std::fs;
use std::path::{Path, PathBuf};
use std::time::Instant;

use rayon::prelude::*;
use serde::Serialize;

use super::{SynthError, SynthOptions, divers, group_name, stream};
use crate::gesture::Gesture;
use crate::keypoints::{Coverage, Layout};
use crate::sdg11::{Recording, write};

/// What was written.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SynthSummary {
    pub root: PathBuf,
    pub clips: usize,
    pub divers: usize,
    pub degrade: &'static str,
    pub seed: u64,
    /// Frame files written per variant (clip frames less the deliberately missing ones).
    pub frame_files: [usize; 2],
    /// Frame files left out on purpose, per variant.
    pub missing_files: [usize; 2],
    /// Clips shot at 15 FPS (frame duplicated).
    pub fps15_clips: usize,
    pub streams: usize,
    pub stream_frames: usize,
    /// Detection coverage of the clips per variant (holistic, hands).
    pub coverage: [Coverage; 2],
    pub seconds: f64,
}

/// Items of work [`generate_with_progress`] reports (clips plus recordings), for a progress bar.
pub fn work_units(opts: &SynthOptions) -> u64 {
    (opts.classes.len() * opts.clips_per_class + opts.streams) as u64
}

const VARIANTS: [Layout; 2] = [Layout::Holistic, Layout::Hands];

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> SynthError + '_ {
    move |source| SynthError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn prepare(out: &Path, overwrite: bool) -> Result<(), SynthError> {
    for layout in VARIANTS {
        let dir = out.join(layout.name());
        if dir.exists() {
            let occupied = fs::read_dir(&dir).map_err(io(&dir))?.next().is_some();
            if occupied && !overwrite {
                return Err(SynthError::NotEmpty(dir));
            }
            fs::remove_dir_all(&dir).map_err(io(&dir))?;
        }
    }
    Ok(())
}

/// Write the set described by `opts` under `out` (see [`generate_with_progress`]).
pub fn generate(out: &Path, opts: &SynthOptions) -> Result<SynthSummary, SynthError> {
    generate_with_progress(out, opts, &|_| {})
}

/// Write `<out>/holistic/` and `<out>/hands/`, each with `<CLASS>/<seq>/<frame>.npy` (float64, sequences
/// from 1, frames from 0), `manifest.csv` (`clip,group`) and `streams/<name>.npy` + `.csv`.
/// `progress` is called with the number of finished items (see [`work_units`]).
pub fn generate_with_progress(
    out: &Path,
    opts: &SynthOptions,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<SynthSummary, SynthError> {
    let started = Instant::now();
    opts.validate()?;
    prepare(out, opts.overwrite)?;
    let divers = divers(opts);

    let jobs: Vec<(Gesture, usize)> = opts
        .classes
        .iter()
        .flat_map(|g| (1..=opts.clips_per_class).map(move |s| (*g, s)))
        .collect();
    struct Done {
        rel: String,
        group: String,
        written: [usize; 2],
        missing: [usize; 2],
        fps15: bool,
        coverage: [Coverage; 2],
    }
    let done: Vec<Done> = jobs
        .par_iter()
        .map(|(g, seq)| {
            let clip = super::clip_with(opts, &divers, *g, *seq);
            let mut written = [0; 2];
            let mut coverage = [Coverage::default(); 2];
            for (v, layout) in VARIANTS.into_iter().enumerate() {
                let dir = out.join(layout.name()).join(g.name()).join(seq.to_string());
                fs::create_dir_all(&dir).map_err(io(&dir))?;
                let frames = clip.frames(layout);
                for (k, frame) in frames.iter().enumerate() {
                    if clip.missing(layout).contains(&k) {
                        continue;
                    }
                    write::write_frame_npy(&dir.join(format!("{k}.npy")), frame)
                        .map_err(SynthError::Write)?;
                    written[v] += 1;
                }
                coverage[v] = Coverage::of(frames);
            }
            progress(1);
            Ok(Done {
                rel: clip.rel_path(),
                group: group_name(clip.diver),
                written,
                missing: [clip.missing[0].len(), clip.missing[1].len()],
                fps15: clip.fps15,
                coverage,
            })
        })
        .collect::<Result<_, SynthError>>()?;

    let rows: Vec<(String, String)> = done.iter().map(|d| (d.rel.clone(), d.group.clone())).collect();
    for layout in VARIANTS {
        write::write_manifest(&out.join(layout.name()).join("manifest.csv"), &rows)
            .map_err(SynthError::Write)?;
    }

    let stream_frames: Vec<usize> = (0..opts.streams)
        .into_par_iter()
        .map(|i| {
            let rec = stream::recording(opts, &divers, i);
            for layout in VARIANTS {
                let dir = out.join(layout.name()).join("streams");
                let r = Recording {
                    name: rec.name.clone(),
                    frames: rec.frames(layout).to_vec(),
                    fps: super::FPS,
                    segments: rec.segments.clone(),
                };
                write::write_recording(&dir, &r).map_err(SynthError::Write)?;
            }
            progress(1);
            Ok(rec.holistic.len())
        })
        .collect::<Result<_, SynthError>>()?;

    let total = done.len().max(1) as f64;
    let mean_cov = |v: usize| {
        let sum = |f: fn(&Coverage) -> f64| done.iter().map(|d| f(&d.coverage[v])).sum::<f64>() / total;
        Coverage {
            pose: sum(|c| c.pose),
            left_hand: sum(|c| c.left_hand),
            right_hand: sum(|c| c.right_hand),
        }
    };
    Ok(SynthSummary {
        root: out.to_path_buf(),
        clips: done.len(),
        divers: opts.divers,
        degrade: opts.degrade.name(),
        seed: opts.seed,
        frame_files: [0, 1].map(|v| done.iter().map(|d| d.written[v]).sum()),
        missing_files: [0, 1].map(|v| done.iter().map(|d| d.missing[v]).sum()),
        fps15_clips: done.iter().filter(|d| d.fps15).count(),
        streams: opts.streams,
        stream_frames: stream_frames.iter().sum(),
        coverage: [mean_cov(0), mean_cov(1)],
        seconds: started.elapsed().as_secs_f64(),
    })
}
