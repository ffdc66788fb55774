//! Subcommands, one file each: argument parsing and printing only; the work happens in the library.

mod bench;
mod choice;
mod config;
mod eval;
mod extract;
mod import_onnx;
mod import_torch;
mod inspect;
mod predict;
mod progress;
mod run;
mod synth;
mod train;
mod tune;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "diverlink", version, about = "Diver hand signals -> BlueROV2 commands", long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Generate synthetic divers in the SDG11 layout
    Synth(synth::Args),
    /// Summarise an SDG11-layout keypoint folder: clips, frames, detection coverage, defects
    Inspect(inspect::Args),
    /// Train the ST-TR and MLP pair (or one model) into a model bundle
    Train(train::Args),
    /// Batch inference: windows or frames from .npy to raw logits .npy
    Predict(predict::Args),
    /// Import an ST-TR saved from the authors' PyTorch ActionTransformer
    ImportTorch(import_torch::Args),
    /// Import an exported ONNX classifier into a bundle (feature `onnx`)
    ImportOnnx(import_onnx::Args),
    /// Measure batch-1 inference latency of a bundle's models on this machine
    Bench(bench::Args),
    /// Evaluate recognisers and the fused engine on SDG11-layout data
    Eval(eval::Args),
    /// Fit temperatures, fusion weights and thresholds on a validation split
    Tune(tune::Args),
    /// Print or check engine configuration files
    Config(config::Args),
    /// Run the mission: keypoints -> engine -> mission -> BlueROV2 over MAVLink
    Run(run::Args),
    /// Extract keypoints from video into the SDG11 layout
    Extract(extract::Args),
}

pub fn main() -> ExitCode {
    // The fused training ops parallelise through rayon. candle's own pool for its remaining elementwise
    // ops spins while it waits for its workers, which on a small or shared machine costs more than it
    // saves (twice the epoch time measured on 2 cores), so every command that trains (train, eval,
    // tune) keeps it on the calling thread unless the user asks otherwise.
    if std::env::var_os("CANDLE_NUM_THREADS").is_none() {
        // SAFETY: this runs first thing in the process, before it starts any other thread, so nothing
        // reads the environment concurrently.
        unsafe { std::env::set_var("CANDLE_NUM_THREADS", "1") };
    }
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Synth(args) => synth::run(args),
        Command::Inspect(args) => inspect::run(args),
        Command::Train(args) => train::run(args),
        Command::Predict(args) => predict::run(args),
        Command::ImportTorch(args) => import_torch::run(args),
        Command::ImportOnnx(args) => import_onnx::run(args),
        Command::Bench(args) => bench::run(args),
        Command::Eval(args) => eval::run(args),
        Command::Tune(args) => tune::run(args),
        Command::Config(args) => config::run(args),
        Command::Run(args) => run::run(args),
        Command::Extract(args) => extract::run(args),
    };
    match result {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::from(2)
        }
    }
}
