//! `diverlink config`: print the default engine config, or check files (deployment files with `[engine]`,
//! `[mission]` and `[link]` sections, or engine configs alone).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use diverlink::config::{Config, Deployment, check_chain};
use diverlink::default_bundle_dir;
use diverlink::fsm::MissionConfig;

#[derive(clap::Args)]
pub struct Args {
    /// Print the default config: the default bundle's engine.toml when present, else the built-in one
    #[arg(long, conflicts_with = "check")]
    print_default: bool,
    /// Print the built-in defaults instead of the bundle's tuned config
    #[arg(long, requires = "print_default")]
    builtin: bool,
    /// Validate config files: deployment files (`[engine]`, `[mission]`, `[link]`, checked together) or
    /// engine configs; errors name the dotted key; exit status 1 if any is invalid
    #[arg(long, value_name = "FILE", num_args = 1..)]
    check: Vec<PathBuf>,
    /// With --check: also check that each engine config agrees with this mission config on STOP, as
    /// `diverlink run` does before it starts
    #[arg(long, value_name = "FILE", requires = "check")]
    mission_config: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if args.print_default {
        if args.builtin {
            print!("{}", Config::default().to_toml_string());
            return Ok(ExitCode::SUCCESS);
        }
        let dir = default_bundle_dir();
        let path = dir.join(diverlink::config::BUNDLE_CONFIG_FILE);
        if path.exists() {
            // The shipped file, comments (what it was tuned on) included; validated first.
            Config::from_file(&path)?;
            let text =
                std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
            print!("{text}");
        } else {
            print!("{}", Config::default().to_toml_string());
        }
        return Ok(ExitCode::SUCCESS);
    }
    if args.check.is_empty() {
        anyhow::bail!("nothing to do: pass --print-default or --check FILE");
    }
    let mission = args
        .mission_config
        .as_deref()
        .map(|p| MissionConfig::from_file(p).map(|m| (p, m)))
        .transpose()?;
    let mut bad = 0;
    for path in &args.check {
        let text = std::fs::read_to_string(path).unwrap_or_default();
        if Deployment::is_deployment_text(&text) {
            let checked = Deployment::from_file(path).map_err(anyhow::Error::from).and_then(
                |_| match &mission {
                    Some((mp, _)) => anyhow::bail!(
                        "{}: a deployment config has its own `[mission]`; --mission-config {} does not apply",
                        path.display(),
                        mp.display()
                    ),
                    None => Ok(()),
                },
            );
            match checked {
                Ok(()) => println!("{}: ok (deployment: engine, mission, link)", path.display()),
                Err(e) => {
                    eprintln!("{e:#}");
                    bad += 1;
                }
            }
            continue;
        }
        let checked = Config::from_file(path)
            .map_err(anyhow::Error::from)
            .and_then(|c| match &mission {
                Some((mp, m)) => check_chain(&c, m)
                    .with_context(|| format!("{} with mission config {}", path.display(), mp.display())),
                None => Ok(()),
            });
        match checked {
            Ok(()) => println!("{}: ok", path.display()),
            Err(e) => {
                eprintln!("{e:#}");
                bad += 1;
            }
        }
    }
    Ok(if bad == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
