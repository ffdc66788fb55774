//! The evaluation protocols behind `diverlink eval`.
//!
//! - **Training protocol** (`data` without `bundle`): the paper's stratified 80/20 split (grouped by
//!   diver or recording day when the data has a manifest), repeated over `runs` seeds; each run trains
//!   the ST-TR, MLP and LSTM on its training side only and tests the three and the fused engine.
//! - **Bundle protocol** (`bundle` given, or no data at all): one bundle on every clip of the data (or
//!   on a synthetic set generated in memory with a seed of its own).
//!
//! Continuous recordings are scored with the engine's streaming decisions; in the training protocol
//! each run's recordings are split like the clips, so the engine never streams what it trained on.
//!
//! This file holds the options, the entry point and what both flows share (data loading, engine config,
//! stream scoring, sweeps, figures); `train_runs` and `bundle_eval` are the two flows.

mod bundle_eval;
mod train_runs;

pub(crate) use train_runs::{averaged, train_options};

use std::path::{Path, PathBuf};
use std::time::Instant;

use sha2::{Digest, Sha256};

use crate::progress::{Progress, Task};

use self::bundle_eval::run_bundle;
use self::train_runs::run_training;
use super::EvalError;
use super::clips::ClipOutcome;
use super::plots::{self, Drawn, Series};
use super::report::{Model, Report, SweepReport};
use super::streams::{self, StreamMetrics, StreamOptions};
use super::sweep::{self, Corruption, HAND_DROPOUT_LEVELS, JITTER_LEVELS};
use crate::config::Config;
use crate::default_bundle_dir;
use crate::engine::Engine;
use crate::keypoints::{Coords, Layout};
use crate::recognisers::{Bundle, SttrPreset};
use crate::sdg11::augment::Augment;
use crate::sdg11::{self, Clip, LoadOptions, Recording};
use crate::synth::{self, Degrade, SynthOptions};

/// Seed of the built-in synthetic test set; the default bundle is trained on other seeds.
pub const SYNTH_EVAL_SEED: u64 = 0x5EED_E7A1;

/// The built-in synthetic test set used when no data is given: small, so the run stays well under a
/// minute in release mode, and deterministic.
pub fn synthetic_test_options() -> SynthOptions {
    SynthOptions {
        seed: SYNTH_EVAL_SEED,
        clips_per_class: 8,
        divers: 4,
        degrade: Degrade::Tank,
        streams: 2,
        stream_secs: (45.0, 60.0),
        ..SynthOptions::default()
    }
}

/// Everything an evaluation needs.
#[derive(Debug, Clone)]
pub struct EvalOptions {
    /// SDG11-layout root; `None` evaluates on the built-in synthetic set.
    pub data: Option<PathBuf>,
    /// Evaluate this bundle instead of training (the default bundle when `data` is `None`).
    pub bundle: Option<PathBuf>,
    /// Engine config; default: the bundle's `engine.toml`, else the built-in default.
    pub config: Option<PathBuf>,
    pub runs: usize,
    pub seed: u64,
    pub test_frac: f64,
    /// Epochs of the sequence models and of the MLP in the training protocol.
    pub epochs: usize,
    pub mlp_epochs: usize,
    /// Weight average of the models trained per run (`train --ema-epochs`).
    pub ema_epochs: Option<f64>,
    pub preset: SttrPreset,
    /// Coordinate frame of the normaliser trained per run (training protocol).
    pub coords: Coords,
    /// Augmentation of the models trained per run (training protocol).
    pub augment: Augment,
    pub sweep: bool,
    /// Also run the held-out families check (`eval::transfer::check`) on the evaluated bundle.
    pub family_check: bool,
    /// Skip defective clips instead of failing.
    pub lenient: bool,
    /// Synthetic set used when `data` is `None`.
    pub synthetic: SynthOptions,
    /// Where report.md, report.json, the PNGs and each run's bundle go.
    pub out: PathBuf,
    /// Where the clips, streams and sweeps are reported as they are scored.
    pub progress: Progress,
    /// The command line, for the report.
    pub command: String,
}

impl EvalOptions {
    pub fn new(out: PathBuf) -> EvalOptions {
        EvalOptions {
            data: None,
            bundle: None,
            config: None,
            runs: 5,
            seed: 0,
            test_frac: 0.2,
            epochs: 40,
            mlp_epochs: 15,
            ema_epochs: Some(5.0),
            preset: SttrPreset::Paper,
            coords: Coords::Body,
            augment: Augment::transfer(),
            sweep: false,
            family_check: true,
            lenient: false,
            synthetic: synthetic_test_options(),
            out,
            progress: Progress::silent(),
            command: String::new(),
        }
    }
}

/// A finished evaluation: the report (already written) and every clip's outcome.
pub struct Evaluation {
    pub report: Report,
    pub outcomes: Vec<ClipOutcome>,
}

fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

pub(crate) fn load_config(
    explicit: Option<&Path>,
    bundle_dir: &Path,
) -> Result<(Config, String, String), EvalError> {
    let (config, source) = match explicit {
        Some(p) => (Config::from_file(p)?, p.display().to_string()),
        None => {
            let own = bundle_dir.join("engine.toml");
            let source = if own.exists() {
                own.display().to_string()
            } else {
                "built-in default".into()
            };
            (Config::for_bundle_dir(bundle_dir)?, source)
        }
    };
    let hash = sha256_hex(config.to_toml_string().as_bytes());
    Ok((config, source, hash))
}

/// Stream every recording through a fresh engine and score its decisions.
pub fn score_recordings(
    bundle: &Bundle,
    config: &Config,
    recordings: &[&Recording],
    opts: &StreamOptions,
    pb: &dyn Task,
) -> Result<StreamMetrics, EvalError> {
    use rayon::prelude::*;
    // One engine per recording, as in deployment; recordings are independent, so they run in parallel.
    let scored: Vec<StreamMetrics> = recordings
        .par_iter()
        .map(|rec| -> Result<StreamMetrics, EvalError> {
            let mut engine = Engine::new(bundle, config.clone())?;
            let fps = rec.frame_rate();
            let mut steps = Vec::with_capacity(rec.frames.len());
            for (i, frame) in rec.frames.iter().enumerate() {
                if let Some(d) = engine.push(frame, i as f64 / fps)? {
                    steps.push(streams::Step::from(&d));
                }
            }
            pb.advance(1);
            Ok(streams::score_steps(rec, &steps, opts))
        })
        .collect::<Result<_, _>>()?;
    let mut total = StreamMetrics::default();
    for m in &scored {
        total.merge(m);
    }
    Ok(total)
}

struct Loaded {
    clips: Vec<Clip>,
    recordings: Vec<Recording>,
    layout: Layout,
    root: PathBuf,
    description: String,
    notes: Vec<String>,
}

fn load_data(opts: &EvalOptions, synth_layout: Layout) -> Result<Loaded, EvalError> {
    match &opts.data {
        Some(dir) => {
            let lo = LoadOptions {
                lenient: opts.lenient,
                ..LoadOptions::default()
            };
            let ds = sdg11::load(dir, &lo)?;
            let mut notes = Vec::new();
            if !ds.report.rejected.is_empty() {
                notes.push(format!(
                    "{} clips rejected while loading (lenient mode)",
                    ds.report.rejected.len()
                ));
            }
            Ok(Loaded {
                clips: ds.clips,
                recordings: ds.recordings,
                layout: ds.layout,
                root: ds.root,
                description: dir.display().to_string(),
                notes,
            })
        }
        None => {
            let s = &opts.synthetic;
            s.validate()?;
            let description = format!(
                "synthetic divers generated in memory: seed {}, {} clips per class, {} divers, {:?} degradation, \
                 {} recordings of {:.0}-{:.0} s",
                s.seed, s.clips_per_class, s.divers, s.degrade, s.streams, s.stream_secs.0, s.stream_secs.1
            );
            Ok(Loaded {
                clips: synth::clips(s, synth_layout),
                recordings: synth::recordings(s, synth_layout),
                layout: synth_layout,
                root: PathBuf::from("<synthetic>"),
                description,
                notes: vec![format!(
                    "no --data: the test set is synthetic (seed {}), generated on the fly with a seed different \
                     from the bundle's training data",
                    s.seed
                )],
            })
        }
    }
}

fn draw_figures(report: &mut Report, out: &Path) -> Result<(), EvalError> {
    let mut without_text = false;
    for (key, m) in report.models.clone() {
        let name = format!("confusion_{key}.png");
        let title = format!("{} - summed over {} run(s)", model_title(&key), report.runs);
        let drawn = plots::confusion_png(&m.pooled_confusion(), &title, &out.join(&name))?;
        without_text |= drawn == Drawn::WithoutText;
        report.figures.push(name);
    }
    if let Some(sw) = report.sweep.clone() {
        for (points, name, title, x) in [
            (
                &sw.hand_dropout,
                "sweep_hand_dropout.png",
                "Accuracy under hand drop-out",
                "share of frames without hands",
            ),
            (
                &sw.jitter,
                "sweep_jitter.png",
                "Accuracy under keypoint jitter",
                "jitter sigma",
            ),
        ] {
            if points.is_empty() {
                continue;
            }
            let series: Vec<Series> = Model::ALL
                .iter()
                .filter(|m| points[0].accuracy.contains_key(m.key()))
                .map(|m| Series {
                    name: m.title().to_string(),
                    points: points.iter().map(|p| (p.level, p.accuracy[m.key()])).collect(),
                })
                .collect();
            let drawn = plots::curves_png(&series, title, x, "accuracy", &out.join(name))?;
            without_text |= drawn == Drawn::WithoutText;
            report.figures.push(name.to_string());
        }
    }
    if without_text {
        report
            .notes
            .push("no usable font was found: the PNG figures were drawn without labels".into());
    }
    Ok(())
}

fn model_title(key: &str) -> &'static str {
    Model::ALL
        .iter()
        .find(|m| m.key() == key)
        .map_or("model", |m| m.title())
}

/// Run an evaluation and write report.json, report.md and the figures into `opts.out`.
pub fn run(opts: &EvalOptions) -> Result<Evaluation, EvalError> {
    let started = Instant::now();
    std::fs::create_dir_all(&opts.out).map_err(|source| EvalError::Io {
        path: opts.out.clone(),
        source,
    })?;
    let fixed_bundle = match (&opts.bundle, &opts.data) {
        (Some(b), _) => Some(b.clone()),
        (None, None) => Some(default_bundle_dir()),
        (None, Some(_)) => None,
    };
    match fixed_bundle {
        Some(dir) => run_bundle(opts, &dir, started),
        None => run_training(opts, started),
    }
}

fn sweeps(
    bundle: &Bundle,
    config: &Config,
    clips: &[&Clip],
    seed: u64,
    progress: &Progress,
) -> Result<SweepReport, EvalError> {
    let pb = progress.start(
        "sweep",
        ((HAND_DROPOUT_LEVELS.len() + JITTER_LEVELS.len()) * clips.len()) as u64,
    );
    let hand_dropout = sweep::sweep(
        bundle,
        config,
        clips,
        &HAND_DROPOUT_LEVELS,
        Corruption::HandDropout,
        seed,
        &|| pb.advance(1),
    )?;
    let jitter = sweep::sweep(
        bundle,
        config,
        clips,
        &JITTER_LEVELS,
        Corruption::Jitter,
        seed ^ 0x7177,
        &|| pb.advance(1),
    )?;
    drop(pb);
    Ok(SweepReport { hand_dropout, jitter })
}

fn finish(opts: &EvalOptions, report: &mut Report, started: Instant) -> Result<(), EvalError> {
    draw_figures(report, &opts.out)?;
    report.seconds = started.elapsed().as_secs_f64();
    report.write(&opts.out)?;
    Ok(())
}
