//! `diverlink eval`: recognisers and the fused engine on SDG11-layout data (see docs/evaluation.md).

use super::choice::named;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use diverlink::eval::protocol::{self, EvalOptions};
use diverlink::eval::transfer::{self, TransferOptions};
use diverlink::recognisers::SttrPreset;
use diverlink::synth::Families;

use super::train::{AugmentArg, CoordsArg};

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum ProtocolArg {
    /// The training protocol with --data, the bundle protocol with --bundle or without data.
    Standard,
    /// Train on some synthetic families, test on families never used in training (or test --bundle).
    Transfer,
}

fn parse_families(s: &str) -> Result<Families, String> {
    Families::parse(s).map_err(|e| e.to_string())
}

#[derive(clap::Args)]
pub struct Args {
    /// standard, or transfer: held-out synthetic families (docs/evaluation.md, "Held-out families").
    #[arg(long, value_enum, default_value = "standard")]
    protocol: ProtocolArg,
    /// Transfer: families of the training set (with --bundle: those the bundle was trained on).
    /// Default: train, or classic with --bundle. Spec syntax as `diverlink synth --families`.
    #[arg(long, value_name = "SPEC", value_parser = parse_families)]
    train_families: Option<Families>,
    /// Transfer: families of the held-out test set (default: holdout).
    #[arg(long, value_name = "SPEC", value_parser = parse_families)]
    holdout_families: Option<Families>,
    /// Transfer: training clips per class (default 24).
    #[arg(long)]
    train_clips_per_class: Option<usize>,
    /// Transfer: training divers (default 8).
    #[arg(long)]
    train_divers: Option<usize>,
    /// Transfer: training recordings of 40-60 s (default 6).
    #[arg(long)]
    train_streams: Option<usize>,
    /// Transfer: divers of every test set (default 4).
    #[arg(long)]
    test_divers: Option<usize>,
    /// Transfer: test only in-family and held-out, not each held-out axis on its own.
    #[arg(long)]
    no_per_axis: bool,
    /// SDG11-layout data root (class folders, optional streams/ and manifest.csv). Without it: the
    /// default bundle on a small synthetic test set generated in memory.
    #[arg(long)]
    data: Option<PathBuf>,
    /// Evaluate this bundle on the whole data set instead of training per run.
    #[arg(long)]
    bundle: Option<PathBuf>,
    /// Engine config (TOML); default: the bundle's engine.toml, else the built-in default.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Stochastic runs (seeds seed, seed+1, ...) of the training protocol.
    #[arg(long, default_value_t = 5)]
    runs: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Share of clips in the test split.
    #[arg(long, default_value_t = 0.2)]
    test_frac: f64,
    /// Epochs of the ST-TR and LSTM per run (training protocol). Under the transfer augmentation the
    /// ST-TR is still learning at 20 (docs/evaluation.md).
    #[arg(long, default_value_t = 40)]
    epochs: usize,
    /// Epochs of the MLP per run (training protocol).
    #[arg(long, default_value_t = 15)]
    mlp_epochs: usize,
    /// Weight average of the models trained per run, in epochs (as `diverlink train --ema-epochs`; 0: the
    /// raw weights).
    #[arg(long, default_value_t = 5.0)]
    ema_epochs: f64,
    /// ST-TR variant trained per run.
    #[arg(long, value_parser = named::<SttrPreset>(), default_value = "paper")]
    preset: SttrPreset,
    /// Coordinate frame of the normalisation trained per run: body (the default) or image (the paper's
    /// reproduction setting).
    #[arg(long, value_enum, default_value = "body")]
    coords: CoordsArg,
    /// Augmentation recipe of the models trained per run (as `diverlink train --augment`).
    #[arg(long, value_enum, default_value = "transfer")]
    augment: AugmentArg,
    /// Report directory (report.md, report.json, PNG figures, per-run bundles).
    #[arg(long, default_value = "eval-report")]
    out: PathBuf,
    /// Also write every clip's true and predicted label per model (JSON lines).
    #[arg(long)]
    predictions: Option<PathBuf>,
    /// Robustness sweep: hand drop-out 0..65% and jitter sigma 0..0.02 on the test split.
    #[arg(long)]
    sweep: bool,
    /// Skip the held-out families check (the evaluated bundle, or the first run's, on synthetic
    /// families it was not trained on; a few seconds; docs/evaluation.md).
    #[arg(long)]
    no_family_check: bool,
    /// Skip defective clips instead of failing.
    #[arg(long)]
    lenient: bool,
    /// Synthetic test set only: clips per class (no --data; transfer: per test set, default 12).
    #[arg(long)]
    synth_clips_per_class: Option<usize>,
    /// Synthetic test set only: continuous recordings (no --data; transfer: per test set of 60-90 s,
    /// default 6).
    #[arg(long)]
    synth_streams: Option<usize>,
    /// Hide the progress bar.
    #[arg(long)]
    quiet: bool,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(args.runs > 0, "--runs must be at least 1");
    anyhow::ensure!(
        args.test_frac > 0.0 && args.test_frac < 1.0,
        "--test-frac must be strictly between 0 and 1, got {}",
        args.test_frac
    );
    anyhow::ensure!(
        args.epochs > 0 && args.mlp_epochs > 0,
        "--epochs and --mlp-epochs must be positive"
    );
    if args.data.is_some() && (args.synth_clips_per_class.is_some() || args.synth_streams.is_some()) {
        anyhow::bail!("--synth-clips-per-class and --synth-streams only apply without --data");
    }
    let mut opts = EvalOptions::new(args.out.clone());
    opts.data = args.data.clone();
    opts.bundle = args.bundle.clone();
    opts.config = args.config.clone();
    opts.runs = args.runs;
    opts.seed = args.seed;
    opts.test_frac = args.test_frac;
    opts.epochs = args.epochs;
    opts.mlp_epochs = args.mlp_epochs;
    opts.ema_epochs = (args.ema_epochs > 0.0).then_some(args.ema_epochs);
    opts.preset = args.preset;
    opts.coords = args.coords.coords();
    opts.augment = args.augment.recipe();
    opts.sweep = args.sweep;
    opts.family_check = !args.no_family_check;
    opts.lenient = args.lenient;
    if let Some(n) = args.synth_clips_per_class {
        opts.synthetic.clips_per_class = n;
    }
    if let Some(n) = args.synth_streams {
        opts.synthetic.streams = n;
    }
    opts.progress = super::progress::bars(!args.quiet);
    opts.command = std::env::args().collect::<Vec<_>>().join(" ");
    if args.protocol == ProtocolArg::Transfer {
        return run_transfer(&args, &opts);
    }
    let transfer_only = args.train_families.is_some()
        || args.holdout_families.is_some()
        || args.train_clips_per_class.is_some()
        || args.train_divers.is_some()
        || args.train_streams.is_some()
        || args.test_divers.is_some()
        || args.no_per_axis;
    anyhow::ensure!(
        !transfer_only,
        "--train-families, --holdout-families, --train-*, --test-divers and --no-per-axis only apply with \
         --protocol transfer"
    );

    let what = match (&args.data, &args.bundle) {
        (Some(d), Some(b)) => format!("bundle {} on {}", b.display(), d.display()),
        (Some(d), None) => format!("{} runs of training and testing on {}", args.runs, d.display()),
        (None, b) => format!(
            "bundle {} on the built-in synthetic test set",
            b.clone().unwrap_or_else(diverlink::default_bundle_dir).display()
        ),
    };
    let result = protocol::run(&opts).with_context(|| format!("evaluating {what}"))?;
    let report = &result.report;

    if let Some(path) = &args.predictions {
        let file = std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
        let mut w = std::io::BufWriter::new(file);
        for o in &result.outcomes {
            serde_json::to_writer(&mut w, o)?;
            writeln!(w).with_context(|| format!("writing {}", path.display()))?;
        }
        w.flush().with_context(|| format!("writing {}", path.display()))?;
    }

    println!("data:   {}", report.data);
    println!("split:  {}", report.split);
    if let Some(b) = &report.bundle {
        println!("bundle: {} (sha256 {})", b.dir, &b.hash[..b.hash.len().min(16)]);
    }
    println!(
        "config: {} (sha256 {})",
        report.config_source,
        &report.config_hash[..report.config_hash.len().min(16)]
    );
    println!(
        "runs:   {} ({} test clips per run)\n",
        report.runs, report.test_clips
    );
    if let Some(c) = &report.family_check {
        println!(
            "how far to trust it: the figures below come from this data's own divers, cameras and noise; \
             the bundle on"
        );
        for line in c.lines() {
            println!("  {line}");
        }
        println!();
    }
    print_summary(&report.summary_table(), &report.notes, &args.out, report.seconds);
    if let Some(p) = &args.predictions {
        println!("predictions: {}", p.display());
    }
    Ok(ExitCode::SUCCESS)
}

fn run_transfer(args: &Args, opts: &EvalOptions) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(
        args.data.is_none(),
        "--protocol transfer generates its own data; drop --data"
    );
    let defaults = TransferOptions::default();
    let clips_per_class = args.train_clips_per_class.unwrap_or(defaults.clips_per_class);
    let divers = args.train_divers.unwrap_or(defaults.divers);
    let test_divers = args.test_divers.unwrap_or(defaults.test_divers);
    anyhow::ensure!(
        clips_per_class > 0 && divers > 0 && test_divers > 0,
        "--train-clips-per-class, --train-divers and --test-divers must be positive"
    );
    let t = TransferOptions {
        train: args.train_families.clone().unwrap_or_else(|| {
            if args.bundle.is_some() {
                Families::default()
            } else {
                Families::train()
            }
        }),
        holdout: args.holdout_families.clone().unwrap_or_else(Families::holdout),
        clips_per_class,
        divers,
        streams: args.train_streams.unwrap_or(defaults.streams),
        test_clips_per_class: args
            .synth_clips_per_class
            .unwrap_or(defaults.test_clips_per_class),
        test_divers,
        test_streams: args.synth_streams.unwrap_or(defaults.test_streams),
        per_axis: !args.no_per_axis,
        ..defaults
    };
    let what = match &args.bundle {
        Some(b) => format!("bundle {} on held-out families", b.display()),
        None => "the transfer protocol".to_string(),
    };
    let report = transfer::run(opts, &t).with_context(|| format!("evaluating {what}"))?;
    println!("training families: {}", report.train_families);
    println!("held-out families: {}", report.holdout_families);
    println!(
        "bundle: {} (sha256 {}){}",
        report.bundle.dir,
        &report.bundle.hash[..report.bundle.hash.len().min(16)],
        if report.trained { ", trained here" } else { "" }
    );
    println!(
        "seeds:  test data {}{}\n",
        report.test_data_seed,
        match (report.train_data_seed, report.training_seed) {
            (Some(d), Some(t)) => format!(", training data {d}, training {t}"),
            _ => String::new(),
        }
    );
    print_summary(&report.summary_table(), &report.notes, &args.out, report.seconds);
    Ok(ExitCode::SUCCESS)
}

/// What both protocols print last: the summary table, the notes, where the report went.
fn print_summary(table: &str, notes: &[String], out: &std::path::Path, seconds: f64) {
    print!("{table}");
    for n in notes {
        println!("note: {n}");
    }
    println!("\nreport: {} ({seconds:.1} s)", out.join("report.md").display());
}
