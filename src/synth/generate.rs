//! Writing a whole synthetic set to disk in the authors' layout, both extractor variants.

use std::fs;
use std::path::{Path, PathBuf};
use std::time::Instant;

use rayon::prelude::*;
use serde::Serialize;

use super::families::Drawn;
use super::stream::ActionSpan;
use super::variants::Performance;
use super::{SynthError, SynthOptions, clip_jobs, divers, group_name, stream};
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
    /// The family selection, as a spec string (`synth::Families::parse` reads it back).
    pub families: String,
    /// Negative (`NONE`) clips among `clips`.
    pub negatives: usize,
    pub seconds: f64,
}

/// Name of the file under `--out` that says which families, forms and activities were drawn.
pub const FAMILIES_FILE: &str = "families.json";

/// `<out>/families.json`: which families, forms and activities every clip and recording drew.
#[derive(Serialize)]
struct FamiliesFile<'a> {
    families: String,
    clips: Vec<ClipFamilies>,
    recordings: Vec<RecordingFamilies<'a>>,
}

#[derive(Serialize)]
struct ClipFamilies {
    clip: String,
    #[serde(flatten)]
    drawn: Drawn,
    form: Option<String>,
    performance: Option<Performance>,
    activity: Option<&'static str>,
}

#[derive(Serialize)]
struct RecordingFamilies<'a> {
    name: String,
    camera: &'a str,
    noise: &'a str,
    actions: Vec<ActionSpan>,
}

/// Items of work [`generate_with_progress`] reports (clips plus recordings), for a progress bar.
pub fn work_units(opts: &SynthOptions) -> u64 {
    (opts.classes.len() * opts.clips_per_class + opts.negatives + opts.streams) as u64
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
/// Negative clips go to `NONE/<seq>/`. `<out>/families.json` says which families, forms and activities
/// every clip and recording drew. `progress` is called with the number of finished items (see
/// [`work_units`]).
pub fn generate_with_progress(
    out: &Path,
    opts: &SynthOptions,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<SynthSummary, SynthError> {
    let started = Instant::now();
    opts.validate()?;
    prepare(out, opts.overwrite)?;
    let divers = divers(opts);

    let jobs: Vec<(Gesture, usize)> = clip_jobs(opts);
    struct Done {
        rel: String,
        group: String,
        written: [usize; 2],
        missing: [usize; 2],
        fps15: bool,
        coverage: [Coverage; 2],
    }
    let done: Vec<(Done, ClipFamilies)> = jobs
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
            let families = ClipFamilies {
                clip: clip.rel_path(),
                drawn: clip.families,
                form: clip.form.map(|f| f.id(clip.gesture)),
                performance: clip.performance,
                activity: clip.activity.map(|a| a.name()),
            };
            let done = Done {
                rel: clip.rel_path(),
                group: group_name(clip.diver),
                written,
                missing: [clip.missing[0].len(), clip.missing[1].len()],
                fps15: clip.fps15,
                coverage,
            };
            Ok((done, families))
        })
        .collect::<Result<_, SynthError>>()?;
    let (done, clip_families): (Vec<Done>, Vec<ClipFamilies>) = done.into_iter().unzip();

    let rows: Vec<(String, String)> = done.iter().map(|d| (d.rel.clone(), d.group.clone())).collect();
    for layout in VARIANTS {
        write::write_manifest(&out.join(layout.name()).join("manifest.csv"), &rows)
            .map_err(SynthError::Write)?;
    }

    let streams: Vec<(usize, RecordingFamilies)> = (0..opts.streams)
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
            Ok((
                rec.holistic.len(),
                RecordingFamilies {
                    name: rec.name.clone(),
                    camera: rec.camera.name(),
                    noise: rec.noise.name(),
                    actions: rec.actions,
                },
            ))
        })
        .collect::<Result<_, SynthError>>()?;
    let (stream_frames, recordings): (Vec<usize>, Vec<RecordingFamilies>) = streams.into_iter().unzip();
    let spec = opts.families.spec(opts.degrade);
    let path = out.join(FAMILIES_FILE);
    let file = FamiliesFile {
        families: spec.clone(),
        clips: clip_families,
        recordings,
    };
    let json =
        serde_json::to_string_pretty(&file).map_err(|e| SynthError::Write(std::io::Error::other(e)))?;
    fs::write(&path, json + "\n").map_err(io(&path))?;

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
        families: spec,
        negatives: opts.negatives,
        seconds: started.elapsed().as_secs_f64(),
    })
}
