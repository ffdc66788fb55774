//! Training the recognisers on an SDG11-layout data set into a bundle (`diverlink train`).
//!
//! Protocol: the data is checked (`checks`: refused when a class is too small), then an optional held-out
//! test split (never looked at until the end) and a validation split carved from the rest, by diver when
//! the manifest says whose each clip is (`sdg11::partition`); normalisation fitted on the training side only, model
//! selection (best validation accuracy) and the calibration temperature on the validation side.
//! None is learnt from the recordings' idle time where there is any and, by default, from windows and
//! frames built from the clips themselves (`data::ClipNegatives`): the validation side gets its own,
//! so that model selection and calibration see None too without any idle recording, and the test side
//! its own for the figures. Everything is seeded.

mod adam;
pub mod checks;
pub mod data;
pub mod fit;
#[cfg(test)]
mod tests;

use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::gesture::Gesture;
use crate::keypoints::{Coords, Frame, Normaliser};
use crate::recognisers::ModelKind;
use crate::recognisers::bundle::{
    Architecture, Bundle, BundleError, BundleMeta, DataSummary, ModelEntry, Training, Validation,
};
use crate::recognisers::config::{LstmConfig, MlpConfig, SttrConfig, SttrPreset};
use crate::recognisers::lstm::Lstm;
use crate::recognisers::mlp::Mlp;
use crate::recognisers::sttr::Sttr;
use crate::recognisers::weights::Weights;
use crate::recognisers::{TrainRng, seeded_init};
use crate::sdg11::augment::Augment;
pub use crate::sdg11::partition::{Grouping, SplitPolicy};
use crate::sdg11::{Clip, Dataset, Recording};
pub use data::ClipNegatives;
use data::{Samples, idle_windows, negative_windows, rest_frames};
pub use fit::{EpochLog, FitOptions, FitResult, OptimiserKind, Schedule, Trainable};

/// Why training could not run.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error("no training data: {0}")]
    NoData(String),
    #[error(
        "too few clips to train on: {classes} (class and clips); every class needs at least {min}, one each for \
         the held-out test and validation sides and some to learn from"
    )]
    TooFewClips { classes: String, min: usize },
    #[error("clips of {found} frames cannot train a {expected}-frame window model (clip {clip})")]
    ClipLength {
        clip: String,
        found: usize,
        expected: usize,
    },
    #[error("normalisation: {0}")]
    Normalise(#[from] crate::keypoints::normalise::NormaliseError),
    #[error("training computation failed: {0}")]
    Compute(#[from] candle_core::Error),
    #[error(transparent)]
    Bundle(#[from] BundleError),
    #[error("cannot write the training log {path}: {source}")]
    Log {
        path: std::path::PathBuf,
        source: std::io::Error,
    },
}

/// Everything `diverlink train` decides.
#[derive(Debug, Clone)]
pub struct TrainOptions {
    pub models: Vec<ModelKind>,
    pub preset: SttrPreset,
    /// Optimisation of the sequence models.
    pub fit: FitOptions,
    /// Epochs of the MLP (it sees ~60x more samples per epoch than a sequence model).
    pub mlp_epochs: usize,
    /// Share of clips held out as a test split (0 trains on everything but validation).
    pub holdout: f64,
    /// Share of the remaining clips used for validation.
    pub val_frac: f64,
    /// Whether the held-out and validation sides follow the manifest's divers.
    pub split: SplitPolicy,
    pub augment: Augment,
    /// Coordinate frame the normaliser standardises in (image: the paper's; body: diver-centred).
    pub coords: Coords,
    /// Give the sequence models a None class, trained on the clip-built negatives and idle windows of
    /// the recordings (when there is either).
    pub sequence_none: bool,
    /// None samples built from the clips (`None`: only recordings' idle time teaches None).
    pub negatives: Option<ClipNegatives>,
    /// Cap on recording None frames for the MLP, relative to its gesture frames.
    pub mlp_idle_share: f64,
    /// Describes the data on the command line, for the bundle's summary.
    pub source: String,
    pub created_by: String,
}

/// What `train` did: the figures per model, how validation was separated, and what a user should know
/// before trusting them.
#[derive(Debug, Clone)]
pub struct Trained {
    pub models: Vec<ModelReport>,
    pub grouping: Grouping,
    /// From [`checks::check`]: few clips, one diver, no manifest.
    pub warnings: Vec<String>,
}

/// Held-out figures of one trained model.
#[derive(Debug, Clone)]
pub struct ModelReport {
    pub kind: ModelKind,
    pub params: usize,
    pub validation: Validation,
    pub test: Option<Validation>,
    pub temperature: f32,
    pub seconds: f64,
    pub seconds_per_epoch: f64,
    /// Share of clip-built None samples among the last epoch's training samples.
    pub none_share: f64,
    /// Clip-built None samples of the last epoch, if any were built.
    pub clip_negatives: usize,
}

struct SttrT(Sttr);
struct MlpT(Mlp);
struct LstmT(Lstm);

impl Trainable for SttrT {
    fn logits(&self, x: &Tensor, rng: Option<&TrainRng>) -> candle_core::Result<Tensor> {
        self.0.forward_t(x, rng)
    }
    fn sample_shape(&self) -> Vec<usize> {
        vec![self.0.config().window, self.0.config().features]
    }
}
impl Trainable for MlpT {
    fn logits(&self, x: &Tensor, rng: Option<&TrainRng>) -> candle_core::Result<Tensor> {
        self.0.forward_t(x, rng)
    }
    fn sample_shape(&self) -> Vec<usize> {
        vec![self.0.config().features]
    }
}
impl Trainable for LstmT {
    fn logits(&self, x: &Tensor, rng: Option<&TrainRng>) -> candle_core::Result<Tensor> {
        self.0.forward_t(x, rng)
    }
    fn sample_shape(&self) -> Vec<usize> {
        vec![self.0.config().window, self.0.config().features]
    }
}

/// A VarMap holding seeded initial values for `params`.
pub fn seeded_varmap(params: &[(String, Vec<usize>)], seed: u64) -> candle_core::Result<VarMap> {
    let varmap = VarMap::new();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let init = seeded_init(params, &mut rng, &Device::Cpu)?;
    let mut data = varmap.data().lock().expect("varmap lock");
    for (name, t) in init {
        data.insert(name, candle_core::Var::from_tensor(&t)?);
    }
    drop(data);
    Ok(varmap)
}

fn weights_of(varmap: &VarMap, file: &Path) -> candle_core::Result<Weights> {
    let data = varmap.data().lock().expect("varmap lock");
    let tensors: Vec<(String, Tensor)> = data
        .iter()
        .map(|(n, v)| (n.clone(), v.as_tensor().clone()))
        .collect();
    Weights::from_candle(file, tensors.iter().map(|(n, t)| (n, t)))
}

fn write_log(dir: &Path, kind: ModelKind, log: &[EpochLog]) -> Result<String, TrainError> {
    let name = format!("train-log-{}.csv", kind.name());
    let path = dir.join(&name);
    let err = |source| TrainError::Log {
        path: path.clone(),
        source,
    };
    std::fs::create_dir_all(dir).map_err(err)?;
    let mut f = std::fs::File::create(&path).map_err(err)?;
    writeln!(
        f,
        "epoch,lr,train_loss,train_accuracy,val_loss,val_accuracy,seconds,data_seconds,step_seconds,val_seconds,samples"
    )
    .map_err(err)?;
    for e in log {
        writeln!(
            f,
            "{},{:.6e},{:.5},{:.4},{:.5},{:.4},{:.3},{:.3},{:.3},{:.3},{}",
            e.epoch,
            e.lr,
            e.train_loss,
            e.train_accuracy,
            e.val_loss,
            e.val_accuracy,
            e.seconds,
            e.data_seconds,
            e.step_seconds,
            e.val_seconds,
            e.samples
        )
        .map_err(err)?;
    }
    Ok(name)
}

fn evaluate(
    model: &dyn Trainable,
    s: &Samples,
    temperature: f32,
    best_epoch: usize,
) -> candle_core::Result<Validation> {
    let logits = fit::predict_all(model, s, 256, &Device::Cpu)?;
    let (accuracy, nll) = fit::score(&logits, &s.y, temperature);
    Ok(Validation {
        samples: s.n(),
        accuracy,
        nll,
        best_epoch,
    })
}

/// Train the requested models on `ds` and write the bundle to `out`. Returns the per-model figures, how
/// validation was split and the data's warnings.
pub fn train(ds: &Dataset, opts: &TrainOptions, out: &Path) -> Result<Trained, TrainError> {
    if ds.clips.is_empty() {
        return Err(TrainError::NoData(format!(
            "{} holds no clips",
            ds.root.display()
        )));
    }
    let window = ds.clips[0].frames.len();
    if let Some(c) = ds.clips.iter().find(|c| c.frames.len() != window) {
        return Err(TrainError::ClipLength {
            clip: c.path.clone(),
            found: c.frames.len(),
            expected: window,
        });
    }
    let warnings = checks::check(&ds.clips)?;
    let seed = opts.fit.seed;
    let part = crate::sdg11::partition::partition(ds, opts.holdout, opts.val_frac, seed, opts.split);
    let pick = |idx: &[usize]| -> Vec<&Clip> { idx.iter().map(|&i| &ds.clips[i]).collect() };
    let pick_rec = |idx: &[usize]| -> Vec<&Recording> { idx.iter().map(|&i| &ds.recordings[i]).collect() };
    let (train_c, val_c, test_c) = (pick(&part.train), pick(&part.val), pick(&part.test));
    let (train_r, val_r, test_r) = (
        pick_rec(&part.rec_train),
        pick_rec(&part.rec_val),
        pick_rec(&part.rec_test),
    );
    if train_c.is_empty() {
        return Err(TrainError::NoData(
            "every clip went to the validation or test split".into(),
        ));
    }
    let layout = ds.layout;
    let norm_frames = train_c
        .iter()
        .flat_map(|c| c.frames.iter())
        .chain(train_r.iter().flat_map(|r| r.frames.iter()));
    let norm = Normaliser::fit_in(layout, opts.coords, norm_frames)?;

    let mut meta = BundleMeta::new(layout, window);
    meta.normaliser = Some(norm.clone());
    meta.created_by = opts.created_by.clone();
    let mut per_class = BTreeMap::new();
    for c in &ds.clips {
        *per_class.entry(c.label.name().to_string()).or_insert(0usize) += 1;
    }
    meta.data = Some(DataSummary {
        source: opts.source.clone(),
        clips: ds.clips.len(),
        recordings: ds.recordings.len(),
        split: format!(
            "{}test {:.0}% (held out, seed {seed}), validation {:.0}% of the rest (seed {}); recordings shuffled \
             (seed {}) and cut in the same shares; train/val/test clips {}/{}/{}, recordings {}/{}/{}",
            match opts.split {
                // Worded as before grouping existed, so a bundle trained this way is written as it was.
                SplitPolicy::Stratified => "stratified: ".to_string(),
                SplitPolicy::Auto => format!("{}; ", part.grouping.describe()),
            },
            opts.holdout * 100.0,
            opts.val_frac * 100.0,
            seed.wrapping_add(1),
            seed.wrapping_add(2),
            train_c.len(),
            val_c.len(),
            test_c.len(),
            train_r.len(),
            val_r.len(),
            test_r.len()
        ),
        seed,
        per_class,
    });

    let mut weights = BTreeMap::new();
    let mut reports = Vec::new();
    let dev = Device::Cpu;
    for &kind in &opts.models {
        let file = out.join(format!("{}.safetensors", kind.name()));
        let mut fit_opts = opts.fit.clone();
        let (entry_arch, params, result, model): (Architecture, Vec<_>, FitResult, Box<dyn Trainable>);
        let (val_s, test_s);
        let classes: Vec<Gesture>;
        let varmap;
        let (clip_negatives, negatives_used): (usize, Option<ClipNegatives>);
        match kind {
            ModelKind::Sttr | ModelKind::Lstm => {
                let idle_train = idle_windows(train_r.iter().copied(), window);
                let negs = opts.negatives.as_ref().filter(|_| opts.sequence_none);
                let use_none = opts.sequence_none && (!idle_train.is_empty() || negs.is_some());
                let n_classes = if use_none { 12 } else { 11 };
                classes = Gesture::ALL[..n_classes].to_vec();
                let (idle_val, idle_test) = if use_none {
                    (
                        idle_windows(val_r.iter().copied(), window),
                        idle_windows(test_r.iter().copied(), window),
                    )
                } else {
                    (Vec::new(), Vec::new())
                };
                let idle_train = if use_none { idle_train } else { Vec::new() };
                // Validation and test negatives are built once, unaugmented, from seeds of their own.
                let side = |clips: &[&Clip], offset: u64| match negs {
                    Some(n) => negative_windows(
                        clips,
                        n,
                        None,
                        &mut ChaCha8Rng::seed_from_u64(seed.wrapping_add(offset)),
                    ),
                    None => Vec::new(),
                };
                let (neg_val, neg_test) = (side(&val_c, 300), side(&test_c, 400));
                let (arch, p) = if kind == ModelKind::Sttr {
                    let c: SttrConfig = opts.preset.config(layout.len(), window, n_classes);
                    let p = c.params();
                    (Architecture::Sttr(c), p)
                } else {
                    let c = LstmConfig::standard(layout.len(), window, n_classes);
                    let p = c.params();
                    (Architecture::Lstm(c), p)
                };
                params = p;
                varmap = seeded_varmap(&params, seed)?;
                let vb = VarBuilder::from_varmap(&varmap, DType::F32, &dev);
                model = match &arch {
                    Architecture::Sttr(c) => Box::new(SttrT(Sttr::new(c, vb)?)),
                    Architecture::Lstm(c) => Box::new(LstmT(Lstm::new(c, vb)?)),
                    Architecture::Mlp(_) => unreachable!("sequence branch"),
                };
                entry_arch = arch;
                val_s = data::windows(&val_c, &idle_val, &neg_val, &norm, None);
                test_s = data::windows(&test_c, &idle_test, &neg_test, &norm, None);
                let mut aug_rng = ChaCha8Rng::seed_from_u64(seed.wrapping_add(100));
                let mut neg_rng = ChaCha8Rng::seed_from_u64(seed.wrapping_add(500));
                let augment = opts.augment.clone();
                let mut last_negatives = 0usize;
                let epoch_samples = |_epoch: usize| {
                    let built = match negs {
                        Some(n) => negative_windows(&train_c, n, Some(&augment), &mut neg_rng),
                        None => Vec::new(),
                    };
                    last_negatives = built.len();
                    data::windows(
                        &train_c,
                        &idle_train,
                        &built,
                        &norm,
                        Some((&augment, &mut aug_rng)),
                    )
                };
                result = fit::fit(
                    model.as_ref(),
                    &varmap,
                    epoch_samples,
                    &val_s,
                    &fit_opts,
                    kind.name(),
                )?;
                clip_negatives = last_negatives;
                negatives_used = negs.cloned();
            }
            ModelKind::Mlp => {
                classes = Gesture::ALL.to_vec();
                let c = MlpConfig::standard(layout.len(), 12);
                params = c.params();
                varmap = seeded_varmap(&params, seed)?;
                let vb = VarBuilder::from_varmap(&varmap, DType::F32, &dev);
                model = Box::new(MlpT(Mlp::new(&c, vb)?));
                entry_arch = Architecture::Mlp(c);
                let negs = opts.negatives.as_ref();
                let rest = |clips: &[&Clip], rng: &mut ChaCha8Rng| match negs {
                    Some(n) => rest_frames(clips, n.frame_share, rng),
                    None => Vec::new(),
                };
                let rest_val = rest(&val_c, &mut ChaCha8Rng::seed_from_u64(seed.wrapping_add(600)));
                let rest_test = rest(&test_c, &mut ChaCha8Rng::seed_from_u64(seed.wrapping_add(700)));
                val_s = data::frames(&val_c, &val_r, &rest_val, &norm, opts.mlp_idle_share, seed);
                test_s = data::frames(&test_c, &test_r, &rest_test, &norm, opts.mlp_idle_share, seed);
                let mut aug_rng = ChaCha8Rng::seed_from_u64(seed.wrapping_add(200));
                let mut rest_rng = ChaCha8Rng::seed_from_u64(seed.wrapping_add(800));
                let augment = opts.augment.clone();
                let mut last_negatives = 0usize;
                let epoch_samples = |_epoch: usize| {
                    let aug: Vec<Clip> = train_c
                        .iter()
                        .map(|c| {
                            let (frames, label) = augment.apply_labelled(&c.frames, c.label, &mut aug_rng);
                            Clip {
                                frames,
                                label,
                                ..(*c).clone()
                            }
                        })
                        .collect();
                    let refs: Vec<&Clip> = aug.iter().collect();
                    let built = rest(&refs, &mut rest_rng);
                    last_negatives = built.len();
                    data::frames(&refs, &train_r, &built, &norm, opts.mlp_idle_share, seed)
                };
                fit_opts.epochs = opts.mlp_epochs;
                fit_opts.batch = fit_opts.batch.max(256);
                result = fit::fit(
                    model.as_ref(),
                    &varmap,
                    epoch_samples,
                    &val_s,
                    &fit_opts,
                    kind.name(),
                )?;
                clip_negatives = last_negatives;
                negatives_used = negs.cloned();
            }
        }
        let val_logits = fit::predict_all(model.as_ref(), &val_s, 256, &dev)?;
        let temperature = fit::fit_temperature(&val_logits, &val_s.y);
        let validation = evaluate(model.as_ref(), &val_s, temperature, result.best_epoch)?;
        let test = if test_s.n() > 0 {
            Some(evaluate(model.as_ref(), &test_s, temperature, result.best_epoch)?)
        } else {
            None
        };
        let log = write_log(out, kind, &result.log)?;
        let epochs_run = result.log.len();
        // What one epoch trained on: clips and idle windows for a sequence model, hand frames for the MLP.
        let train_samples = result.log.last().map_or(0, |e| e.samples);
        let none_share = clip_negatives as f64 / train_samples.max(1) as f64;
        let negatives_note = negatives_used.map(|n| {
            format!(
                "{}; seed {seed}; last epoch: {clip_negatives} clip-built None samples, {:.0}% of its {train_samples} \
                 samples; validation and test sides built once (seeds {} and {})",
                n.describe(),
                none_share * 100.0,
                seed.wrapping_add(if kind == ModelKind::Mlp { 600 } else { 300 }),
                seed.wrapping_add(if kind == ModelKind::Mlp { 700 } else { 400 }),
            )
        });
        weights.insert(kind, weights_of(&varmap, &file)?);
        *meta.entry_mut(kind) = Some(ModelEntry {
            arch: entry_arch,
            weights: format!("{}.safetensors", kind.name()),
            classes,
            temperature,
            validation: Some(validation.clone()),
            test: test.clone(),
            training: Some(Training {
                seed,
                epochs_run,
                train_samples,
                optimiser: format!("{:?}", fit_opts.optimiser).to_lowercase(),
                lr: fit_opts.lr,
                batch: fit_opts.batch,
                schedule: format!(
                    "{:?}{}",
                    fit_opts.schedule,
                    if fit_opts.schedule == Schedule::Cosine {
                        format!(" (warm-up {} epochs)", fit_opts.warmup_epochs)
                    } else {
                        String::new()
                    }
                )
                .to_lowercase(),
                label_smoothing: fit_opts.label_smoothing,
                ema_epochs: fit_opts.ema_epochs,
                augment: opts.augment.describe(),
                seconds: result.seconds,
                log: Some(log),
                negatives: negatives_note,
            }),
        });
        reports.push(ModelReport {
            kind,
            params: crate::recognisers::config::count_params(&params),
            validation,
            test,
            temperature,
            seconds: result.seconds,
            seconds_per_epoch: result.seconds / epochs_run.max(1) as f64,
            none_share,
            clip_negatives,
        });
    }
    Bundle::write(out, &meta, &weights)?;
    // Read it back through the validating loader: a bundle that does not load is not written silently.
    Bundle::load(out)?;
    Ok(Trained {
        models: reports,
        grouping: part.grouping,
        warnings,
    })
}

/// Frames of a clip set, for callers that fit their own statistics.
pub fn all_frames<'a>(clips: &'a [&Clip]) -> impl Iterator<Item = &'a Frame> {
    clips.iter().flat_map(|c| c.frames.iter())
}
