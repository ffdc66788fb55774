//! The transfer protocol (`diverlink eval --protocol transfer`): train on some families of the
//! synthetic generator and test on families never used in training.
//!
//! The generator's variety is split into families along four axes (`synth::families`: performances,
//! cameras, noise models, non-command activity). A training set is generated from the training
//! families, the models are trained on it with the training protocol's options, and test sets are
//! generated from other divers: one from the training families (in-family), one from the held-out
//! families, and, per axis that differs, one that holds out that axis alone (which axis costs what).
//! With a given bundle there is no training; the training families then say what the bundle was trained
//! on (for the shipped one, the classic families). Everything is generated in memory from fixed seeds.

pub mod check;
mod idle;
mod report;

use std::path::PathBuf;
use std::time::Instant;

use rayon::prelude::*;

pub use self::idle::IdleTally;
pub use self::report::{AxisSplit, FormRow, IdleRow, SetReport, TransferReport, axis_splits};

use super::EvalError;
use super::clips::evaluate_parallel;
use super::protocol::{EvalOptions, averaged, load_config, train_options};
use super::report::{BundleInfo, ModelReport, StreamsReport};
use super::streams::{self, Step, StreamMetrics, StreamOptions};
use crate::config::Config;
use crate::engine::Engine;
use crate::keypoints::Layout;
use crate::progress::Progress;
use crate::recognisers::{Bundle, ModelKind};
use crate::sdg11::{Clip, Dataset, LoadReport, Recording};
use crate::synth::{self, Degrade, Families, SynthOptions, SynthRecording};
use crate::train;

/// Offsets of the data seeds from `--seed`: training and test divers never coincide, and neither set
/// uses the seeds of the shipped bundle's data (42), its tuning (101) or the built-in test set.
pub const TRAIN_DATA_SEED: u64 = 1000;
pub const TEST_DATA_SEED: u64 = 2000;

/// What to generate and hold out.
#[derive(Debug, Clone, PartialEq)]
pub struct TransferOptions {
    /// Families of the training set (with a given bundle: the families it was trained on).
    pub train: Families,
    /// Families of the held-out test set.
    pub holdout: Families,
    pub clips_per_class: usize,
    pub divers: usize,
    pub streams: usize,
    pub stream_secs: (f64, f64),
    /// Per test set.
    pub test_clips_per_class: usize,
    pub test_divers: usize,
    pub test_streams: usize,
    pub test_stream_secs: (f64, f64),
    /// Also test each held-out axis on its own.
    pub per_axis: bool,
}

impl Default for TransferOptions {
    /// Small enough for a couple of minutes on a 2-core machine, training included.
    fn default() -> Self {
        TransferOptions {
            train: Families::train(),
            holdout: Families::holdout(),
            clips_per_class: 24,
            divers: 8,
            streams: 6,
            stream_secs: (40.0, 60.0),
            test_clips_per_class: 12,
            test_divers: 4,
            test_streams: 6,
            test_stream_secs: (60.0, 90.0),
            per_axis: true,
        }
    }
}

/// One test set: its name, families and the axes on which it leaves the training families.
#[derive(Debug, Clone, PartialEq)]
pub struct TestSet {
    pub name: String,
    pub families: Families,
    pub held_out_axes: Vec<&'static str>,
}

pub(crate) fn differs(train: &Families, test: &Families, axis: &str) -> bool {
    match axis {
        "perf" => train.performances != test.performances,
        "camera" => train.cameras != test.cameras,
        "noise" => train.noise_models(Degrade::Tank) != test.noise_models(Degrade::Tank),
        _ => train.activities != test.activities,
    }
}

fn with_axis(base: &Families, from: &Families, axis: &str) -> Families {
    let mut f = base.clone();
    match axis {
        "perf" => f.performances = from.performances.clone(),
        "camera" => f.cameras = from.cameras.clone(),
        "noise" => f.noises = from.noises.clone(),
        _ => f.activities = from.activities.clone(),
    }
    f
}

pub const AXES: [&str; 4] = ["perf", "camera", "noise", "activity"];

/// The test sets of a transfer run, in report order: in-family, held-out, then one per held-out axis.
pub fn test_sets(t: &TransferOptions) -> Vec<TestSet> {
    let axes: Vec<&'static str> = AXES
        .into_iter()
        .filter(|a| differs(&t.train, &t.holdout, a))
        .collect();
    let mut sets = vec![
        TestSet {
            name: "in-family".into(),
            families: t.train.clone(),
            held_out_axes: Vec::new(),
        },
        TestSet {
            name: "held-out".into(),
            families: t.holdout.clone(),
            held_out_axes: axes.clone(),
        },
    ];
    if t.per_axis && axes.len() > 1 {
        for a in &axes {
            sets.push(TestSet {
                name: format!("held-out {a} only"),
                families: with_axis(&t.train, &t.holdout, a),
                held_out_axes: vec![a],
            });
        }
    }
    sets
}

fn synth_options(
    seed: u64,
    families: &Families,
    clips: usize,
    divers: usize,
    streams: usize,
    secs: (f64, f64),
) -> SynthOptions {
    SynthOptions {
        seed,
        clips_per_class: clips,
        divers,
        degrade: Degrade::Tank,
        streams,
        stream_secs: secs,
        families: families.clone(),
        ..SynthOptions::default()
    }
}

/// The training set of a transfer run.
pub fn train_set(seed: u64, t: &TransferOptions) -> SynthOptions {
    synth_options(
        seed.wrapping_add(TRAIN_DATA_SEED),
        &t.train,
        t.clips_per_class,
        t.divers,
        t.streams,
        t.stream_secs,
    )
}

/// A test set of a transfer run: the same divers and clip keys for every set, only the families differ.
pub fn test_set(seed: u64, t: &TransferOptions, families: &Families) -> SynthOptions {
    synth_options(
        seed.wrapping_add(TEST_DATA_SEED),
        families,
        t.test_clips_per_class,
        t.test_divers,
        t.test_streams,
        t.test_stream_secs,
    )
}

/// Stream every recording through a fresh engine; the decision steps of each.
fn stream_steps(bundle: &Bundle, config: &Config, recs: &[Recording]) -> Result<Vec<Vec<Step>>, EvalError> {
    recs.par_iter()
        .map(|rec| {
            let mut engine = Engine::new(bundle, config.clone())?;
            let fps = rec.frame_rate();
            let mut steps = Vec::with_capacity(rec.frames.len());
            for (i, frame) in rec.frames.iter().enumerate() {
                if let Some(d) = engine.push(frame, i as f64 / fps)? {
                    steps.push(Step::from(&d));
                }
            }
            Ok(steps)
        })
        .collect()
}

fn as_recording(r: &SynthRecording, layout: Layout) -> Recording {
    Recording {
        name: r.name.clone(),
        frames: r.frames(layout).to_vec(),
        fps: synth::FPS,
        segments: r.segments.clone(),
    }
}

/// Train a bundle on the training families into `dir`.
fn train_bundle(eval: &EvalOptions, t: &TransferOptions, dir: &std::path::Path) -> Result<f64, EvalError> {
    let started = Instant::now();
    let opts = train_set(eval.seed, t);
    opts.validate()?;
    let ds = Dataset {
        root: PathBuf::from("<synthetic>"),
        layout: Layout::Holistic,
        clips: synth::clips(&opts, Layout::Holistic),
        recordings: synth::recordings(&opts, Layout::Holistic),
        report: LoadReport::default(),
    };
    let source = format!(
        "transfer protocol training set: synthetic seed {}, families {}, {} clips per class, {} divers, {} recordings",
        opts.seed,
        t.train.spec(opts.degrade),
        opts.clips_per_class,
        opts.divers,
        opts.streams
    );
    // The training protocol's options, so both protocols train alike; the LSTM is left out (slow, and
    // not part of the engine).
    let mut options = train_options(eval, eval.seed, &source);
    options.models = vec![ModelKind::Sttr, ModelKind::Mlp];
    train::train(&ds, &options, dir)?;
    Ok(started.elapsed().as_secs_f64())
}

pub(crate) fn evaluate_set(
    seed: u64,
    progress: &Progress,
    t: &TransferOptions,
    set: &TestSet,
    bundle: &Bundle,
    config: &Config,
) -> Result<SetReport, EvalError> {
    let opts = test_set(seed, t, &set.families);
    opts.validate()?;
    let layout = bundle.layout();
    let synth_clips = synth::synth_clips(&opts);
    let clips: Vec<Clip> = synth_clips
        .iter()
        .map(|c| Clip {
            label: c.gesture,
            frames: c.frames_as_loaded(layout),
            path: c.rel_path(),
            group: Some(synth::group_name(c.diver)),
        })
        .collect();
    let refs: Vec<&Clip> = clips.iter().collect();
    let pb = progress.start(&set.name, refs.len() as u64);
    let results = evaluate_parallel(bundle, config, &refs, 0, &|| pb.advance(1))?;
    drop(pb);
    let models = results
        .confusion
        .iter()
        .map(|(m, c)| {
            (
                m.key().to_string(),
                ModelReport::from_runs(std::slice::from_ref(c)),
            )
        })
        .collect();
    let forms = report::form_rows(&synth_clips, &results.outcomes, &t.train);

    let divers = synth::divers(&opts);
    let recs: Vec<SynthRecording> = (0..opts.streams)
        .into_par_iter()
        .map(|i| synth::stream::recording(&opts, &divers, i))
        .collect();
    let plain: Vec<Recording> = recs.iter().map(|r| as_recording(r, layout)).collect();
    let sopts = StreamOptions::default();
    let pb = progress.start("streams", 1);
    let steps = stream_steps(bundle, config, &plain)?;
    drop(pb);
    let mut metrics = StreamMetrics::default();
    let mut tallies: Vec<IdleTally> = Vec::new();
    for ((r, rec), st) in recs.iter().zip(&plain).zip(&steps) {
        metrics.merge(&streams::score_steps(rec, st, &sopts));
        idle::merge(&mut tallies, idle::attribute(r, rec, st, &sopts));
    }
    let streams = (metrics.recordings > 0).then(|| StreamsReport::new(&metrics, sopts.late_s));
    let per_10 = metrics.false_commands_per_min().map(|per_min| per_min * 10.0);
    let non_stop_per_10 = metrics.false_non_stop_per_min().map(|per_min| per_min * 10.0);
    Ok(SetReport {
        name: set.name.clone(),
        families: set.families.spec(opts.degrade),
        held_out_axes: set.held_out_axes.iter().map(|a| a.to_string()).collect(),
        data_seed: opts.seed,
        clips: clips.len(),
        models,
        streams,
        false_commands_per_10min_idle: per_10,
        false_non_stop_per_10min_idle: non_stop_per_10,
        idle: report::idle_rows(&tallies, &t.train),
        forms,
    })
}

/// Run the transfer protocol and write `report.json` and `report.md` into `eval.out`. With
/// `eval.bundle` the bundle is tested (no training); otherwise one is trained into `eval.out/bundle`.
pub fn run(eval: &EvalOptions, t: &TransferOptions) -> Result<TransferReport, EvalError> {
    let started = Instant::now();
    if eval.data.is_some() {
        return Err(EvalError::NoData(
            "the transfer protocol generates its own data; it takes no --data".into(),
        ));
    }
    t.train
        .validate()
        .and_then(|_| t.holdout.validate())
        .map_err(|reason| {
            EvalError::Synth(Box::new(synth::SynthError::Invalid {
                field: "families",
                expected: "a family on every axis but noise and activity".into(),
                found: reason,
            }))
        })?;
    std::fs::create_dir_all(&eval.out).map_err(|source| EvalError::Io {
        path: eval.out.clone(),
        source,
    })?;
    let (dir, training_seconds) = match &eval.bundle {
        Some(b) => (b.clone(), None),
        None => {
            let dir = eval.out.join("bundle");
            let secs = train_bundle(eval, t, &dir)?;
            (dir, Some(secs))
        }
    };
    let bundle = Bundle::load(&dir)?;
    let (config, config_source, config_hash) = load_config(eval.config.as_deref(), &dir)?;
    let sets = test_sets(t);
    let mut reports = Vec::with_capacity(sets.len());
    for set in &sets {
        reports.push(evaluate_set(eval.seed, &eval.progress, t, set, &bundle, &config)?);
    }
    let mut notes = vec![
        "all data is synthetic, generated in memory from the seeds below; a held-out family is one the \
         models never saw in training, not real footage"
            .to_string(),
    ];
    let axes = report::axis_splits(&t.train, &t.holdout);
    for a in axes.iter().filter(|a| !a.overlap.is_empty()) {
        notes.push(format!(
            "{}: {} on both sides, so not held out",
            a.axis,
            a.overlap.join(", ")
        ));
    }
    match training_seconds {
        Some(_) => notes.push(format!(
            "trained from scratch on the training families with the training protocol's options: ST-TR ({} \
             preset, {} epochs) and MLP ({} epochs){}, {} coordinates, seed {}",
            eval.preset.name(),
            eval.epochs,
            eval.mlp_epochs,
            averaged(eval.ema_epochs),
            match eval.coords {
                crate::keypoints::Coords::Image => "image",
                crate::keypoints::Coords::Body => "body",
            },
            eval.seed
        )),
        None => notes.push(
            "a given bundle, not trained here: the training families are those it is said to have been \
             trained on (--train-families)"
                .into(),
        ),
    }
    let train_opts = train_set(eval.seed, t);
    let report = TransferReport {
        protocol: "transfer".into(),
        train_families: t.train.spec(Degrade::Tank),
        holdout_families: t.holdout.spec(Degrade::Tank),
        axes,
        train_data_seed: eval.bundle.is_none().then_some(train_opts.seed),
        test_data_seed: eval.seed.wrapping_add(TEST_DATA_SEED),
        training_seed: eval.bundle.is_none().then_some(eval.seed),
        train_clips: eval
            .bundle
            .is_none()
            .then_some(train_opts.clips_per_class * train_opts.classes.len()),
        train_recordings: eval.bundle.is_none().then_some(train_opts.streams),
        bundle: BundleInfo {
            dir: bundle.dir.display().to_string(),
            hash: bundle.hash(),
        },
        trained: training_seconds.is_some(),
        training_seconds,
        config_source,
        config_hash,
        sets: reports,
        notes,
        seconds: started.elapsed().as_secs_f64(),
        command: eval.command.clone(),
    };
    report.write(&eval.out)?;
    Ok(report)
}
