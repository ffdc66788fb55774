//! The training protocol: `runs` seeded splits of the data; each run trains the ST-TR, MLP and LSTM on its
//! training side only and tests them and the fused engine on the held-out side.

use std::time::Instant;

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use super::{EvalOptions, Evaluation, finish, load_config, load_data, score_recordings, sweeps};
use crate::eval::EvalError;
use crate::eval::clips::evaluate_parallel;
use crate::eval::metrics::Confusion;
use crate::eval::report::{Model, ModelReport, Report, StreamsReport};
use crate::eval::streams::{StreamMetrics, StreamOptions};
use crate::eval::transfer::check;
use crate::keypoints::Layout;
use crate::recognisers::{Bundle, ModelKind};
use crate::sdg11::{self, Clip, Dataset, LoadReport, Recording};
use crate::train::{self, FitOptions, OptimiserKind, Schedule, SplitPolicy, TrainOptions};

fn split_recordings(n: usize, test_frac: f64, seed: u64) -> (Vec<usize>, Vec<usize>) {
    let mut idx: Vec<usize> = (0..n).collect();
    idx.shuffle(&mut ChaCha8Rng::seed_from_u64(seed.wrapping_add(0x5157)));
    let k = if n == 0 {
        0
    } else {
        ((n as f64 * test_frac).round() as usize).clamp(1, n)
    };
    let test = idx[..k].to_vec();
    let train = idx[k..].to_vec();
    (train, test)
}

/// How a report names the weights kept: their moving average, or the raw weights of the best epoch.
pub(crate) fn averaged(ema_epochs: Option<f64>) -> String {
    match ema_epochs {
        Some(e) => format!(", keeping the weights' moving average over {e} epochs"),
        None => ", keeping the raw weights of the best epoch".into(),
    }
}

/// The training options of one run (also the transfer protocol's, so both train alike).
pub(crate) fn train_options(opts: &EvalOptions, seed: u64, source: &str) -> TrainOptions {
    TrainOptions {
        models: vec![ModelKind::Sttr, ModelKind::Mlp, ModelKind::Lstm],
        preset: opts.preset,
        fit: FitOptions {
            epochs: opts.epochs,
            batch: 64,
            lr: 1e-3,
            optimiser: OptimiserKind::Adam,
            weight_decay: 0.01,
            schedule: Schedule::Constant,
            warmup_epochs: 5,
            label_smoothing: 0.0,
            patience: None,
            grad_clip: None,
            ema_epochs: opts.ema_epochs,
            seed,
            progress: opts.progress.clone(),
        },
        mlp_epochs: opts.mlp_epochs,
        // The split is made here; training carves only its validation side from the training clips.
        holdout: 0.0,
        val_frac: 0.15,
        split: SplitPolicy::Auto,
        augment: opts.augment.clone(),
        coords: opts.coords,
        sequence_none: true,
        negatives: Some(train::ClipNegatives::default()),
        mlp_idle_share: 0.25,
        source: source.to_string(),
        created_by: opts.command.clone(),
    }
}

pub(super) fn run_training(opts: &EvalOptions, started: Instant) -> Result<Evaluation, EvalError> {
    let data = load_data(opts, Layout::Holistic)?;
    if data.clips.is_empty() {
        return Err(EvalError::NoData(format!(
            "{} holds no clips",
            data.root.display()
        )));
    }
    let runs = opts.runs.max(1);
    let mut notes = data.notes.clone();
    let all_grouped = data.clips.iter().all(|c| c.group.is_some());
    let groups: std::collections::BTreeSet<&str> =
        data.clips.iter().filter_map(|c| c.group.as_deref()).collect();
    // One diver cannot be split by diver: every clip would land on one side.
    let grouped = all_grouped && groups.len() >= 2;
    if all_grouped && !grouped {
        notes.push(
            "manifest.csv names one diver: the split is stratified, so the test clips come from the diver \
             trained on"
                .into(),
        );
    }
    let seeds: Vec<u64> = (0..runs as u64).map(|r| opts.seed.wrapping_add(r)).collect();
    let mut per_model: Vec<(Model, Vec<Confusion>)> = Vec::new();
    let mut outcomes = Vec::new();
    let mut stream_total = StreamMetrics::default();
    let stream_opts = StreamOptions::default();
    let mut trained = Vec::new();
    let mut sweep_report = None;
    let mut family_check = None;
    let mut config_hashes = Vec::new();
    let mut config_source = String::new();
    let mut test_clips = 0;
    let mut training_lines: Vec<String> = Vec::new();
    for (run, &seed) in seeds.iter().enumerate() {
        let split = if grouped {
            sdg11::split::grouped(&data.clips, opts.test_frac, seed)
        } else {
            sdg11::split::stratified(&data.clips, opts.test_frac, seed)
        };
        let (rec_train, rec_test) = split_recordings(data.recordings.len(), opts.test_frac, seed);
        let train_ds = Dataset {
            root: data.root.clone(),
            layout: data.layout,
            clips: split.train.iter().map(|&i| data.clips[i].clone()).collect(),
            recordings: rec_train.iter().map(|&i| data.recordings[i].clone()).collect(),
            report: LoadReport::default(),
        };
        let bundle_dir = opts.out.join("runs").join(format!("run-{run}"));
        let source = format!(
            "{} (eval run {run}, training side, seed {seed})",
            data.description
        );
        let run_trained = train::train(&train_ds, &train_options(opts, seed, &source), &bundle_dir)?;
        for line in std::iter::once(format!("training: {}", run_trained.grouping.describe()))
            .chain(run_trained.warnings.iter().map(|w| format!("training data: {w}")))
        {
            // A line every run says alike is noted once, with the first run that said it.
            if !training_lines.contains(&line) {
                notes.push(format!("run {run} {line}"));
                training_lines.push(line);
            }
        }
        let bundle = Bundle::load(&bundle_dir)?;
        trained.push(bundle.hash());
        let (config, src, hash) = load_config(opts.config.as_deref(), &bundle_dir)?;
        config_source = src;
        config_hashes.push(hash);

        let test: Vec<&Clip> = split.test.iter().map(|&i| &data.clips[i]).collect();
        test_clips = test.len();
        let pb = opts
            .progress
            .start(&format!("run {}/{runs}", run + 1), test.len() as u64);
        let results = evaluate_parallel(&bundle, &config, &test, run, &|| pb.advance(1))?;
        drop(pb);
        for (m, c) in results.confusion {
            match per_model.iter_mut().find(|(k, _)| *k == m) {
                Some((_, v)) => v.push(c),
                None => per_model.push((m, vec![c])),
            }
        }
        outcomes.extend(results.outcomes);
        let recs: Vec<&Recording> = rec_test.iter().map(|&i| &data.recordings[i]).collect();
        if !recs.is_empty() {
            let pb = opts.progress.start("streams", recs.len() as u64);
            stream_total.merge(&score_recordings(&bundle, &config, &recs, &stream_opts, &*pb)?);
            drop(pb);
        }
        if opts.sweep && run == 0 {
            sweep_report = Some(sweeps(&bundle, &config, &test, seed, &opts.progress)?);
        }
        if opts.family_check && run == 0 {
            family_check = check::maybe_run(&bundle, &config, seed, opts.data.as_deref())?;
        }
    }
    let split = format!(
        "{} {:.0}/{:.0} split of {} clips, one per seed; recordings split {:.0}/{:.0} by the same seed; \
         validation (model selection, calibration) carved from the training side only",
        if grouped {
            "grouped (manifest groups never on both sides)"
        } else {
            "stratified"
        },
        (1.0 - opts.test_frac) * 100.0,
        opts.test_frac * 100.0,
        data.clips.len(),
        (1.0 - opts.test_frac) * 100.0,
        opts.test_frac * 100.0,
    );
    config_hashes.dedup();
    notes.push(format!(
        "each run trains ST-TR ({} preset, {} epochs), MLP ({} epochs) and LSTM ({} epochs) from scratch{}",
        opts.preset.name(),
        opts.epochs,
        opts.mlp_epochs,
        opts.epochs,
        averaged(opts.ema_epochs)
    ));
    if opts.sweep {
        notes.push("the robustness sweep uses the first run's models and test split".into());
    }
    let mut report = Report {
        data: data.description,
        split,
        runs,
        seeds,
        bundle: None,
        trained_bundles: trained,
        config_hash: config_hashes.join(","),
        config_source,
        layout: data.layout.name().to_string(),
        test_clips,
        models: per_model
            .iter()
            .map(|(m, runs)| (m.key().to_string(), ModelReport::from_runs(runs)))
            .collect(),
        streams: (stream_total.recordings > 0).then(|| StreamsReport::new(&stream_total, stream_opts.late_s)),
        sweep: sweep_report,
        family_check,
        figures: Vec::new(),
        notes,
        seconds: 0.0,
        command: opts.command.clone(),
    };
    finish(opts, &mut report, started)?;
    Ok(Evaluation { report, outcomes })
}
