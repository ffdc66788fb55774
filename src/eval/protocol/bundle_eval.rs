//! The bundle protocol: one given bundle (or the default one, when there is no data) on every clip of the
//! data or of the built-in synthetic set.

use std::path::Path;
use std::time::Instant;

use super::{EvalOptions, Evaluation, finish, load_config, load_data, score_recordings, sweeps};
use crate::eval::EvalError;
use crate::eval::clips::{ClipEvaluator, evaluate_parallel};
use crate::eval::report::{BundleInfo, Model, ModelReport, Report, StreamsReport};
use crate::eval::streams::StreamOptions;
use crate::eval::transfer::check;
use crate::recognisers::Bundle;
use crate::sdg11::{Clip, Recording};

pub(super) fn run_bundle(opts: &EvalOptions, dir: &Path, started: Instant) -> Result<Evaluation, EvalError> {
    let bundle = Bundle::load(dir)?;
    let (config, config_source, config_hash) = load_config(opts.config.as_deref(), dir)?;
    let data = load_data(opts, bundle.layout())?;
    if data.clips.is_empty() {
        return Err(EvalError::NoData(format!(
            "{} holds no clips",
            data.root.display()
        )));
    }
    let mut notes = data.notes.clone();
    let eval = ClipEvaluator::new(&bundle, config.clone())?;
    for m in Model::ALL {
        if !eval.models().contains(&m) {
            notes.push(format!("{} left out: the bundle lacks it", m.title()));
        }
    }
    if let Some(src) = bundle
        .meta
        .data
        .as_ref()
        .map(|d| d.source.clone())
        .filter(|s| !s.is_empty())
    {
        notes.push(format!("bundle trained on: {src}"));
    }
    let clips: Vec<&Clip> = data.clips.iter().collect();
    let pb = opts.progress.start("clips", clips.len() as u64);
    let results = evaluate_parallel(&bundle, &config, &clips, 0, &|| pb.advance(1))?;
    drop(pb);

    let recs: Vec<&Recording> = data.recordings.iter().collect();
    let stream_opts = StreamOptions::default();
    let streams = if recs.is_empty() {
        None
    } else {
        let pb = opts.progress.start("streams", recs.len() as u64);
        let m = score_recordings(&bundle, &config, &recs, &stream_opts, &*pb)?;
        drop(pb);
        Some(StreamsReport::new(&m, stream_opts.late_s))
    };
    let sweep = if opts.sweep {
        Some(sweeps(&bundle, &config, &clips, opts.seed, &opts.progress)?)
    } else {
        None
    };

    let family_check = if opts.family_check {
        let source = bundle
            .meta
            .data
            .as_ref()
            .map(|d| std::path::PathBuf::from(&d.source));
        check::maybe_run(&bundle, &config, opts.seed, source.as_deref())?
    } else {
        None
    };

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
    let mut report = Report {
        data: data.description,
        split: "none: the bundle is evaluated on every clip".into(),
        runs: 1,
        seeds: if opts.data.is_none() {
            vec![opts.synthetic.seed]
        } else {
            Vec::new()
        },
        bundle: Some(BundleInfo {
            dir: bundle.dir.display().to_string(),
            hash: bundle.hash(),
        }),
        trained_bundles: Vec::new(),
        config_hash,
        config_source,
        layout: data.layout.name().to_string(),
        test_clips: clips.len(),
        models,
        streams,
        sweep,
        family_check,
        figures: Vec::new(),
        notes,
        seconds: 0.0,
        command: opts.command.clone(),
    };
    finish(opts, &mut report, started)?;
    Ok(Evaluation {
        report,
        outcomes: results.outcomes,
    })
}
