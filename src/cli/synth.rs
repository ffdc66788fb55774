//! `diverlink synth`.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use diverlink::synth::{self, Degrade, Families, SynthOptions};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// Generate synthetic divers in the SDG11 layout (holistic and hands variants of the same clips).
///
/// Writes DIR/holistic/<CLASS>/<seq>/<frame>.npy (225 float64 values per frame) and DIR/hands/... (126),
/// each with manifest.csv (clip,group = diver) and streams/<name>.npy + <name>.csv (continuous recordings
/// with ground-truth segments), and DIR/families.json (the families, sign forms and activities each clip
/// and recording drew). The data is synthetic: see docs/synthetic-divers.md.
#[derive(clap::Args)]
#[command(verbatim_doc_comment)]
pub struct Args {
    /// Output folder (created if needed)
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Random seed: the same seed gives the same files
    #[arg(long, default_value_t = 42)]
    seed: u64,
    /// Clips per class (the paper trains on 60)
    #[arg(long, default_value_t = 60, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    clips_per_class: u64,
    /// Distinct divers the clips are dealt to (the manifest's groups)
    #[arg(long, default_value_t = 12, value_parser = clap::value_parser!(u64).range(1..=10_000))]
    divers: u64,
    /// Degradation: clean (perfect detections), tank (the paper's ~75% / ~35% hand coverage), murky,
    /// flicker, silt (used when --families names no noise model)
    #[arg(long, default_value = "tank", value_parser = parse_degrade)]
    degrade: Degrade,
    /// Families to draw from: a preset (classic, train, holdout, all) and/or axis=family,... parts
    /// joined by '/', axes perf (classic, a, b), camera (standard, near, far, above), noise (clean,
    /// tank, murky, flicker, silt), activity (none, gear, social, lookalike)
    #[arg(long, default_value = "classic", value_name = "SPEC", value_parser = parse_families)]
    families: Families,
    /// Negative clips written as NONE/<seq>: hovering, then non-command activity instead of a sign
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u64).range(0..=100_000))]
    negatives: u64,
    /// Continuous recordings per variant (60 to 120 s each)
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u64).range(0..=1000))]
    streams: u64,
    /// Shortest and longest recording in seconds
    #[arg(long, num_args = 2, value_names = ["MIN", "MAX"], default_values_t = [60.0, 120.0])]
    stream_secs: Vec<f64>,
    /// Frames per clip
    #[arg(long, default_value_t = 60, value_parser = clap::value_parser!(u64).range(2..=10_000))]
    clip_len: u64,
    /// Replace DIR/holistic and DIR/hands if they already exist
    #[arg(long)]
    force: bool,
    /// Print the summary as JSON
    #[arg(long)]
    json: bool,
}

fn parse_degrade(s: &str) -> Result<Degrade, String> {
    Degrade::parse(s).ok_or_else(|| format!("expected clean, tank, murky, flicker or silt, found {s:?}"))
}

fn parse_families(s: &str) -> Result<Families, String> {
    Families::parse(s).map_err(|e| e.to_string())
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let opts = SynthOptions {
        seed: args.seed,
        clips_per_class: args.clips_per_class as usize,
        divers: args.divers as usize,
        degrade: args.degrade,
        streams: args.streams as usize,
        stream_secs: (args.stream_secs[0], args.stream_secs[1]),
        clip_len: args.clip_len as usize,
        overwrite: args.force,
        families: args.families,
        negatives: args.negatives as usize,
        ..SynthOptions::default()
    };
    let bar = ProgressBar::with_draw_target(Some(synth::work_units(&opts)), ProgressDrawTarget::stderr());
    if !std::io::stderr().is_terminal() {
        bar.set_draw_target(ProgressDrawTarget::hidden());
    }
    bar.set_style(
        ProgressStyle::with_template("{spinner} synth [{bar:40}] {pos}/{len} clips+streams {elapsed}")
            .context("progress bar template")?
            .progress_chars("=> "),
    );
    let summary = synth::generate_with_progress(&args.out, &opts, &|n| bar.inc(n))
        .with_context(|| format!("generating synthetic divers into {}", args.out.display()))?;
    bar.finish_and_clear();

    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "wrote {} clips ({} classes x {}, {} divers, noise {}, seed {}) and {} recordings under {} in {:.1} s",
        summary.clips,
        opts.classes.len(),
        opts.clips_per_class,
        summary.divers,
        opts.families
            .noise_models(opts.degrade)
            .iter()
            .map(|d| d.name())
            .collect::<Vec<_>>()
            .join(", "),
        summary.seed,
        summary.streams,
        args.out.display(),
        summary.seconds
    );
    for (v, name) in ["holistic", "hands"].iter().enumerate() {
        let c = &summary.coverage[v];
        println!(
            "  {name:<8} {:>6} frame files ({} left out), coverage pose {:.2} left hand {:.2} right hand {:.2}",
            summary.frame_files[v], summary.missing_files[v], c.pose, c.left_hand, c.right_hand
        );
    }
    println!(
        "  {} clips at 15 FPS (duplicated frames); {} stream frames",
        summary.fps15_clips, summary.stream_frames
    );
    println!(
        "  families {}; {} negative clips; per-clip families in {}",
        summary.families,
        summary.negatives,
        args.out.join(diverlink::synth::FAMILIES_FILE).display()
    );
    Ok(ExitCode::SUCCESS)
}
