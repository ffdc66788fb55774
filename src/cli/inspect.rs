//! `diverlink inspect`: what an SDG11-layout folder holds, and what is wrong with it.

use std::path::PathBuf;
use std::process::ExitCode;

use diverlink::gesture::Gesture;
use diverlink::keypoints::{Coverage, Layout};
use diverlink::sdg11::summary::Summary;
use diverlink::sdg11::{CLIP_LEN, LengthPolicy, LoadOptions, load_detailed};

#[derive(Clone, Copy, clap::ValueEnum)]
enum Policy {
    Resample,
    Pad,
    Crop,
    Keep,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum LayoutArg {
    Holistic,
    Hands,
}

#[derive(clap::Args)]
#[command(
    after_help = "Exit status: 0 when the tree loads, 1 when a file is bad (strict mode) or the \
folder is not an SDG11 tree, 2 on other errors."
)]
pub struct Args {
    /// Data root: <DIR>/<CLASS>/<seq>/<frame>.npy or <DIR>/<CLASS>/<seq>.npy,
    /// optional streams/ and manifest.csv
    dir: PathBuf,
    /// Print the summary as JSON (for tools)
    #[arg(long)]
    json: bool,
    /// Skip defective clips and list them instead of failing on the first one
    #[arg(long)]
    lenient: bool,
    /// Skip folders that are not a class name (with a warning) instead of failing
    #[arg(long)]
    skip_unknown: bool,
    /// Frames per clip after length handling
    #[arg(long, default_value_t = CLIP_LEN as u64, value_parser = clap::value_parser!(u64).range(1..))]
    len: u64,
    /// What to do with clips of another length
    #[arg(long, value_enum, default_value = "resample")]
    length_policy: Policy,
    /// Insist on one layout (default: the layout of most clips)
    #[arg(long, value_enum)]
    layout: Option<LayoutArg>,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let opts = LoadOptions {
        target_len: args.len as usize,
        length_policy: match args.length_policy {
            Policy::Resample => LengthPolicy::Resample,
            Policy::Pad => LengthPolicy::Pad,
            Policy::Crop => LengthPolicy::Crop,
            Policy::Keep => LengthPolicy::Keep,
        },
        lenient: args.lenient,
        skip_unknown_classes: args.skip_unknown,
        layout: args.layout.map(|l| match l {
            LayoutArg::Holistic => Layout::Holistic,
            LayoutArg::Hands => Layout::Hands,
        }),
    };
    let loaded = match load_detailed(&args.dir, &opts) {
        Ok(l) => l,
        Err(e) => {
            if args.json {
                let err = serde_json::json!({"error": {"path": e.path(), "reason": e.reason()}});
                println!("{}", serde_json::to_string_pretty(&err)?);
            }
            eprintln!("error: {e}");
            if !args.lenient {
                eprintln!("hint: --lenient skips defective clips and lists them");
            }
            return Ok(ExitCode::from(1));
        }
    };
    let summary = Summary::of(&loaded);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print_table(&summary);
    }
    Ok(ExitCode::SUCCESS)
}

fn pct(x: f64) -> String {
    format!("{:.1}%", 100.0 * x)
}

fn cov(c: &Coverage) -> String {
    format!(
        "{:>7} {:>7} {:>7}",
        pct(c.pose),
        pct(c.left_hand),
        pct(c.right_hand)
    )
}

fn print_table(s: &Summary) {
    println!(
        "{}: {} layout, {} values per frame, {} clips",
        s.root, s.layout, s.feature_size, s.clips
    );
    if let Some(r) = &s.frames_per_clip {
        println!("frames per clip after length handling: {}..{}", r.min, r.max);
    }
    println!();
    println!(
        "{:<10} {:>6} {:>7} {:>9} {:>7} {:>7} {:>7} {:>7}",
        "class", "clips", "frames", "src len", "pose", "left", "right", "filled"
    );
    // Class-index order, as the models number the classes.
    let ordered = Gesture::ALL
        .iter()
        .filter_map(|g| s.classes.get_key_value(g.name()));
    for (name, c) in ordered {
        let src = format!(
            "{}..{}",
            c.source_frames_per_clip.min, c.source_frames_per_clip.max
        );
        println!(
            "{name:<10} {:>6} {:>7} {src:>9} {} {:>7}",
            c.clips,
            c.frames,
            cov(&c.coverage),
            c.filled_gaps
        );
    }
    let frames: usize = s.classes.values().map(|c| c.frames).sum();
    println!(
        "{:<10} {:>6} {:>7} {:>9} {} {:>7}",
        "total",
        s.clips,
        frames,
        "",
        cov(&s.coverage),
        s.filled_gaps
    );
    println!();
    println!(
        "filled gaps (missing frame files): {}   resized clips: {}",
        s.filled_gaps, s.resized_clips
    );
    if s.groups > 0 {
        println!("manifest: {} groups over {} clips", s.groups, s.grouped_clips);
    }
    if !s.streams.is_empty() {
        println!();
        println!(
            "{:<16} {:>7} {:>8} {:>9} {:>8} {:>7} {:>7} {:>7}",
            "stream", "frames", "seconds", "segments", "gestures", "pose", "left", "right"
        );
        for r in &s.streams {
            println!(
                "{:<16} {:>7} {:>8.1} {:>9} {:>8} {}",
                r.name,
                r.frames,
                r.seconds,
                r.segments,
                r.gestures,
                cov(&r.coverage)
            );
        }
    }
    if !s.rejected.is_empty() {
        println!();
        println!("rejected ({}):", s.rejected.len());
        for r in &s.rejected {
            println!("  {}: {}", r.path, r.reason);
        }
    }
    if !s.warnings.is_empty() {
        const SHOWN: usize = 20;
        println!();
        println!("warnings ({}):", s.warnings.len());
        for w in s.warnings.iter().take(SHOWN) {
            println!("  {w}");
        }
        if s.warnings.len() > SHOWN {
            println!("  ... and {} more (--json lists all)", s.warnings.len() - SHOWN);
        }
    }
}
