//! `diverlink import-torch`: an ST-TR state dict saved from PyTorch (safetensors) into a bundle.

use super::choice::named;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use diverlink::keypoints::{Layout, Normaliser};
use diverlink::recognisers::torch_import::{self, ImportOptions};
use diverlink::recognisers::{Bundle, SttrPreset};

#[derive(clap::Args)]
pub struct Args {
    /// The state dict as safetensors, with PyTorch's parameter names.
    #[arg(long)]
    weights: PathBuf,
    /// Which variant the weights are.
    #[arg(long, value_parser = named::<SttrPreset>())]
    preset: SttrPreset,
    /// Values per frame: 225 (holistic) or 126 (hands).
    #[arg(long)]
    features: usize,
    /// Frames per window.
    #[arg(long, default_value_t = 60)]
    window: usize,
    /// Normalisation statistics (.npz with arrays `mu` and `std`).
    #[arg(long)]
    norm: Option<PathBuf>,
    /// Bundle directory to write.
    #[arg(long)]
    out: PathBuf,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let (layout, norm) = layout_and_norm(args.features, args.norm.as_deref())?;
    let opts = ImportOptions {
        preset: args.preset,
        features: args.features,
        window: args.window,
    };
    let (meta, weights) = torch_import::import_sttr(&args.weights, &opts, norm)?;
    Bundle::write(&args.out, &meta, &torch_import::weights_map(weights))?;
    let bundle = Bundle::load(&args.out)?;
    let what = format!("{} preset", args.preset.name());
    report_import(&args.weights, &what, bundle.classes().len(), layout, &bundle);
    Ok(ExitCode::SUCCESS)
}

/// The line both import commands end with: what was imported, as what, and the written bundle's hash.
pub(super) fn report_import(source: &Path, what: &str, classes: usize, layout: Layout, bundle: &Bundle) {
    println!(
        "imported {} ({what}, {classes} classes, {} layout{}) into {}  sha256 {}",
        source.display(),
        layout.name(),
        if bundle.normaliser().is_some() {
            ", with normalisation"
        } else {
            ""
        },
        bundle.dir.display(),
        &bundle.hash()[..16]
    );
}

/// The layout `--features` names and the normalisation statistics of `--norm`, shared by the import
/// commands.
pub(super) fn layout_and_norm(
    features: usize,
    norm: Option<&Path>,
) -> anyhow::Result<(Layout, Option<Normaliser>)> {
    let layout = Layout::from_len(features)
        .ok_or_else(|| anyhow::anyhow!("--features must be 225 (holistic) or 126 (hands), got {features}"))?;
    let norm = norm.map(|p| torch_import::read_norm_npz(p, layout)).transpose()?;
    Ok((layout, norm))
}
