//! `diverlink train`: train the ST-TR + MLP pair (or one model) on an SDG11-layout folder into a bundle.

use super::choice::named;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use diverlink::config::Config;
use diverlink::eval::transfer::check;
use diverlink::keypoints::{Coords, Layout};
use diverlink::recognisers::Bundle;
use diverlink::recognisers::{ModelKind, SttrPreset};
use diverlink::sdg11::augment::Augment;
use diverlink::sdg11::{self, LoadOptions};
use diverlink::train::{self, FitOptions, OptimiserKind, Schedule, SplitPolicy, TrainOptions};

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum AugmentArg {
    /// What changes between cameras and divers: mirror image (LEFT/RIGHT swap labels), build, the
    /// diver seen from another direction (camera pitch and yaw), camera roll, distance and position,
    /// tempo and onset, 15 FPS footage, hand drop-out, noise on each part's scale (the default;
    /// docs/models.md).
    Transfer,
    /// Jitter 0.01, scale 0.9..1.1, time warp 0.9 or 1.1 (the paper's recipe).
    Paper,
    /// The paper's recipe plus bursty hand drop-out and 15 FPS duplication.
    Underwater,
    None,
}

impl AugmentArg {
    pub fn recipe(self) -> Augment {
        match self {
            AugmentArg::Transfer => Augment::transfer(),
            AugmentArg::Paper => Augment::paper(),
            AugmentArg::Underwater => Augment::underwater(),
            AugmentArg::None => Augment::none(),
        }
    }
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum CoordsArg {
    /// Shoulder-centred pose, hand shapes relative to their wrist, wrists relative to the shoulders
    /// (the default: divers at other places and distances in the picture look alike).
    Body,
    /// Raw image coordinates: the paper's normalisation, for reproducing it and for the authors'
    /// models.
    Image,
}

impl CoordsArg {
    pub fn coords(self) -> Coords {
        match self {
            CoordsArg::Body => Coords::Body,
            CoordsArg::Image => Coords::Image,
        }
    }
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum SplitArg {
    /// Held-out test and validation by diver when manifest.csv names every clip's diver (and there
    /// are enough divers), stratified per class otherwise.
    Auto,
    /// Stratified per class whatever the manifest says.
    Stratified,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum LayoutArg {
    Holistic,
    Hands,
}

#[derive(clap::Args)]
pub struct Args {
    /// SDG11-layout data root (class folders, optional streams/ and manifest.csv).
    #[arg(long)]
    data: PathBuf,
    /// Bundle directory to write.
    #[arg(long)]
    out: PathBuf,
    /// Train only this model (default: the ST-TR and MLP pair).
    #[arg(long, value_parser = named::<ModelKind>())]
    model: Option<ModelKind>,
    /// ST-TR variant.
    #[arg(long, value_parser = named::<SttrPreset>(), default_value = "paper")]
    preset: SttrPreset,
    /// Epochs of the sequence models.
    #[arg(long, default_value_t = 100)]
    epochs: usize,
    /// Epochs of the per-frame MLP.
    #[arg(long, default_value_t = 30)]
    mlp_epochs: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[arg(long, default_value_t = 64)]
    batch: usize,
    #[arg(long, default_value_t = 1e-3)]
    lr: f64,
    #[arg(long, value_parser = named::<OptimiserKind>(), default_value = "adam")]
    optimiser: OptimiserKind,
    /// Decoupled weight decay (AdamW only).
    #[arg(long, default_value_t = 0.01)]
    weight_decay: f64,
    #[arg(long, value_parser = named::<Schedule>(), default_value = "constant")]
    schedule: Schedule,
    /// Warm-up epochs of the cosine schedule.
    #[arg(long, default_value_t = 5)]
    warmup: usize,
    #[arg(long, default_value_t = 0.0)]
    label_smoothing: f64,
    /// Clip the gradient norm to this value.
    #[arg(long)]
    grad_clip: Option<f64>,
    /// Stop after this many epochs without a better validation accuracy.
    #[arg(long)]
    patience: Option<usize>,
    /// Validate and keep a moving average of the weights over about this many epochs (0: the raw
    /// weights; docs/models.md, "The weights' moving average").
    #[arg(long, default_value_t = 5.0)]
    ema_epochs: f64,
    /// Share of clips held out as a test split, reported at the end and never used for training or
    /// selection. None by default: with a few divers each one is worth more to the model than to a
    /// report (docs/models.md); the validation diver and the held-out families check say how far to
    /// trust the bundle.
    #[arg(long, default_value_t = 0.0)]
    holdout: f64,
    /// Share of the remaining clips used for validation (model selection, calibration).
    #[arg(long, default_value_t = 0.15)]
    val_frac: f64,
    /// How the held-out and validation sides are chosen.
    #[arg(long, value_enum, default_value = "auto")]
    split: SplitArg,
    /// Augmentation recipe.
    #[arg(long, value_enum, default_value = "transfer")]
    augment: AugmentArg,
    /// Coordinate frame of the normalisation: body (the default) or image (the paper's reproduction
    /// setting; see docs/models.md).
    #[arg(long, value_enum, default_value = "body")]
    coords: CoordsArg,
    /// Keep the sequence models at the 11 SDG11 classes (no None class, so no clip-built negatives for
    /// them either).
    #[arg(long)]
    no_sequence_none: bool,
    /// Build no None samples from the clips: None is then learnt only from the recordings' idle time
    /// (without recordings the ST-TR has no None class). See docs/models.md.
    #[arg(long)]
    no_clip_negatives: bool,
    /// Clip-built None windows per clip for the sequence models (each epoch draws new ones).
    #[arg(long, default_value_t = 0.5)]
    negative_share: f64,
    /// Train on this layout (holistic data can be reduced to hands).
    #[arg(long, value_enum)]
    layout: Option<LayoutArg>,
    /// Skip the check on synthetic held-out families after training (a few seconds: the new bundle on
    /// performances, cameras, noise and non-command activity it was not trained on; docs/models.md).
    #[arg(long)]
    no_family_check: bool,
    /// Hide the progress bar.
    #[arg(long)]
    quiet: bool,
    /// Worker threads of the training ops (0: one per core, or RAYON_NUM_THREADS). The results do not
    /// depend on it: every parallel step splits its work the same way whatever the thread count.
    #[arg(long, default_value_t = 0)]
    threads: usize,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    for (name, v) in [("--holdout", args.holdout), ("--val-frac", args.val_frac)] {
        anyhow::ensure!((0.0..0.9).contains(&v), "{name} must be in [0, 0.9), got {v}");
    }
    anyhow::ensure!(
        (0.0..=4.0).contains(&args.negative_share),
        "--negative-share must be in [0, 4], got {}",
        args.negative_share
    );
    anyhow::ensure!(
        args.batch > 0 && args.epochs > 0,
        "--batch and --epochs must be positive"
    );
    let layout = args.layout.map(|l| match l {
        LayoutArg::Holistic => Layout::Holistic,
        LayoutArg::Hands => Layout::Hands,
    });
    let mut ds = sdg11::load(&args.data, &LoadOptions::default())
        .with_context(|| format!("loading training data from {}", args.data.display()))?;
    if layout == Some(Layout::Hands) && ds.layout == Layout::Holistic {
        for c in &mut ds.clips {
            c.frames = c.frames.iter().map(|f| f.to_hands()).collect();
        }
        for r in &mut ds.recordings {
            r.frames = r.frames.iter().map(|f| f.to_hands()).collect();
        }
        ds.layout = Layout::Hands;
    } else if let Some(l) = layout {
        anyhow::ensure!(
            l == ds.layout,
            "the data is {}, cannot train a {} model on it",
            ds.layout.name(),
            l.name()
        );
    }
    let models = match args.model {
        Some(m) => vec![m],
        None => vec![ModelKind::Sttr, ModelKind::Mlp],
    };
    let augment = args.augment.recipe();
    let created_by = format!(
        "diverlink {}",
        std::env::args().skip(1).collect::<Vec<_>>().join(" ")
    );
    let opts = TrainOptions {
        models,
        preset: args.preset,
        fit: FitOptions {
            epochs: args.epochs,
            batch: args.batch,
            lr: args.lr,
            optimiser: args.optimiser,
            weight_decay: args.weight_decay,
            schedule: args.schedule,
            warmup_epochs: args.warmup,
            label_smoothing: args.label_smoothing,
            patience: args.patience,
            grad_clip: args.grad_clip,
            ema_epochs: (args.ema_epochs > 0.0).then_some(args.ema_epochs),
            seed: args.seed,
            progress: super::progress::bars(!args.quiet),
        },
        mlp_epochs: args.mlp_epochs,
        holdout: args.holdout,
        val_frac: args.val_frac,
        split: match args.split {
            SplitArg::Auto => SplitPolicy::Auto,
            SplitArg::Stratified => SplitPolicy::Stratified,
        },
        augment,
        coords: args.coords.coords(),
        sequence_none: !args.no_sequence_none,
        negatives: (!args.no_clip_negatives).then(|| train::ClipNegatives {
            window_share: args.negative_share,
            ..train::ClipNegatives::default()
        }),
        mlp_idle_share: 0.25,
        source: args.data.display().to_string(),
        created_by,
    };
    eprintln!(
        "train: {} clips, {} recordings, {} layout, {} coordinates, seed {}",
        ds.clips.len(),
        ds.recordings.len(),
        ds.layout.name(),
        opts.coords.name(),
        args.seed
    );
    // Said before the minutes of training as well as in the summary; a refusal comes from train itself.
    if let Ok(warnings) = train::checks::check(&ds.clips) {
        for w in warnings {
            eprintln!("warning: {w}");
        }
    }
    let trained = if args.threads > 0 {
        rayon::ThreadPoolBuilder::new()
            .num_threads(args.threads)
            .build()
            .context("starting the training threads")?
            .install(|| train::train(&ds, &opts, &args.out).map_err(anyhow::Error::from))?
    } else {
        train::train(&ds, &opts, &args.out)?
    };
    for r in &trained.models {
        let test = r
            .test
            .as_ref()
            .map(|t| format!("test acc {:.3} ({} samples)", t.accuracy, t.samples))
            .unwrap_or_else(|| "no test split".into());
        println!(
            "{:<5} {:>7} params  val acc {:.3} ({} samples, best epoch {})  {test}  T={:.3}  {:.1} s ({:.2} s/epoch)",
            r.kind.name(),
            r.params,
            r.validation.accuracy,
            r.validation.samples,
            r.validation.best_epoch,
            r.temperature,
            r.seconds,
            r.seconds_per_epoch
        );
        if r.clip_negatives > 0 {
            println!(
                "      clip-built None: {} samples, {:.0}% of the last epoch's",
                r.clip_negatives,
                r.none_share * 100.0
            );
        }
    }
    println!("{}", trained.grouping.describe());
    for w in &trained.warnings {
        println!("warning: {w}");
    }
    // The bundle is written by now: a failed check is said, never a failed training.
    let tested = trained.models.iter().any(|r| r.test.is_some());
    if !args.no_family_check
        && let Err(e) = family_check(&args, tested)
    {
        println!("warning: held-out families check failed: {e:#}");
    }
    println!("wrote {}", args.out.display());
    Ok(ExitCode::SUCCESS)
}

/// How far to trust the test (or validation) accuracy above, which comes from the training data's own
/// divers, cameras and noise: the new bundle on synthetic families it has not seen, beside it.
fn family_check(args: &Args, tested: bool) -> anyhow::Result<()> {
    let bundle = Bundle::load(&args.out).with_context(|| format!("loading {}", args.out.display()))?;
    let config = Config::for_bundle_dir(&args.out)?;
    match check::maybe_run(&bundle, &config, args.seed, Some(&args.data))? {
        Some(c) => {
            let figure = if tested {
                "the test accuracy above is"
            } else {
                "the validation accuracy above (whose divers also chose the epoch) is"
            };
            println!(
                "how far to trust it: {figure} in-family (the cameras, noise and ways of signing of the \
                 training data); the new bundle on"
            );
            for line in c.lines() {
                println!("  {line}");
            }
        }
        None => println!("held-out families check: skipped (the engine needs both the ST-TR and the MLP)"),
    }
    Ok(())
}
