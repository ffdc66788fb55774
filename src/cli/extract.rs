//! `diverlink extract`: video -> keypoints in the SDG11 layout.

use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    /// A video file, or a folder of class-named subfolders of videos (or SDG11-named video files)
    #[arg(long)]
    input: PathBuf,
    /// Output root: <out>/<CLASS>/<seq>/<frame>.npy (a single video: <out>/<frame>.npy)
    #[arg(long)]
    out: PathBuf,
    /// holistic: 225 values (pose + hands); hands: 126 values (palm detector + hands)
    #[arg(long, default_value = "holistic")]
    mode: ModeArg,
    /// Run every frame from scratch instead of tracking (slower; as the authors' extractor did)
    #[arg(long)]
    static_image_mode: bool,
    /// One-Euro landmark smoothing (less jitter, slight lag on fast motion)
    #[arg(long)]
    smooth: bool,
    /// Minimum detector score
    #[arg(long, default_value_t = 0.5)]
    min_detection_confidence: f32,
    /// Minimum landmark presence to keep a part
    #[arg(long, default_value_t = 0.5)]
    min_tracking_confidence: f32,
    /// Folder with the converted models (default: models/mediapipe from scripts/setup-vision.sh)
    #[arg(long)]
    models: Option<PathBuf>,
    /// ONNX Runtime threads per model
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Write the per-video summary as JSON here
    #[arg(long)]
    report: Option<PathBuf>,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum ModeArg {
    Holistic,
    Hands,
}

#[cfg(not(feature = "video"))]
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let _ = (
        args.input,
        args.out,
        args.mode,
        args.static_image_mode,
        args.smooth,
        args.models,
        args.report,
    );
    let _ = (
        args.min_detection_confidence,
        args.min_tracking_confidence,
        args.threads,
        ModeArg::Hands,
    );
    anyhow::bail!("this diverlink was built without video support; rebuild with `--features video`")
}

#[cfg(feature = "video")]
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    use anyhow::Context;
    use diverlink::vision::{self, ExtractOptions, Mode, PipelineOptions, smoothing::OneEuroParams};

    let mode = match args.mode {
        ModeArg::Holistic => Mode::Holistic,
        ModeArg::Hands => Mode::Hands,
    };
    anyhow::ensure!(
        args.input.exists(),
        "input {} does not exist",
        args.input.display()
    );
    let pipeline = PipelineOptions {
        model_dir: args.models.unwrap_or_else(vision::default_model_dir),
        static_image_mode: args.static_image_mode,
        min_detection_confidence: args.min_detection_confidence,
        min_tracking_confidence: args.min_tracking_confidence,
        smoothing: args.smooth.then_some(OneEuroParams::MEDIAPIPE_POSE),
        threads: args.threads,
        lite_hands: false,
        parallel_hands: true,
        pose_threads: None,
    };
    let opts = ExtractOptions {
        mode,
        pipeline,
        progress: super::progress::bars(true),
    };
    let report = vision::extract_folder(&args.input, &args.out, &opts)
        .with_context(|| format!("extracting {}", args.input.display()))?;
    for v in &report.videos {
        println!(
            "{:<24} {:>5} frames  pose {:>5.1}%  left {:>5.1}%  right {:>5.1}%  {:>6.1} fps",
            v.clip,
            v.frames,
            100.0 * v.pose,
            100.0 * v.left_hand,
            100.0 * v.right_hand,
            v.frames as f64 / v.seconds.max(1e-9)
        );
    }
    for i in &report.ignored {
        eprintln!("ignored {i}");
    }
    for (v, why) in &report.skipped {
        eprintln!("skipped {}: {why}", v.display());
    }
    println!(
        "extract: {} videos, {} frames in {:.1} s ({:.1} fps) -> {}; {} skipped",
        report.videos.len(),
        report.frames,
        report.seconds,
        report.frames as f64 / report.seconds.max(1e-9),
        args.out.display(),
        report.skipped.len()
    );
    if let Some(path) = &args.report {
        std::fs::write(path, serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(if report.videos.is_empty() {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}
