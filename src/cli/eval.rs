//! `diverlink eval`: recognisers and the fused engine on SDG11-layout data (see docs/evaluation.md).

use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use diverlink::eval::protocol::{self, EvalOptions};
use diverlink::recognisers::SttrPreset;

use super::train::{AugmentArg, CoordsArg};

#[derive(clap::Args)]
pub struct Args {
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
    /// ST-TR variant trained per run.
    #[arg(long, value_enum, default_value = "paper")]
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
    /// Skip defective clips instead of failing.
    #[arg(long)]
    lenient: bool,
    /// Synthetic test set only: clips per class (no --data).
    #[arg(long)]
    synth_clips_per_class: Option<usize>,
    /// Synthetic test set only: continuous recordings (no --data).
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
    opts.preset = args.preset;
    opts.coords = args.coords.coords();
    opts.augment = args.augment.recipe();
    opts.sweep = args.sweep;
    opts.lenient = args.lenient;
    if let Some(n) = args.synth_clips_per_class {
        opts.synthetic.clips_per_class = n;
    }
    if let Some(n) = args.synth_streams {
        opts.synthetic.streams = n;
    }
    opts.progress = !args.quiet && std::io::stderr().is_terminal();
    opts.command = std::env::args().collect::<Vec<_>>().join(" ");

    let what = match (&args.data, &args.bundle) {
        (Some(d), Some(b)) => format!("bundle {} on {}", b.display(), d.display()),
        (Some(d), None) => format!("{} runs of training and testing on {}", args.runs, d.display()),
        (None, b) => format!(
            "bundle {} on the built-in synthetic test set",
            b.clone()
                .unwrap_or_else(diverlink::recognisers::default_bundle_dir)
                .display()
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
    print!("{}", report.summary_table());
    for n in &report.notes {
        println!("note: {n}");
    }
    println!(
        "\nreport: {} ({:.1} s)",
        args.out.join("report.md").display(),
        report.seconds
    );
    if let Some(p) = &args.predictions {
        println!("predictions: {}", p.display());
    }
    Ok(ExitCode::SUCCESS)
}
