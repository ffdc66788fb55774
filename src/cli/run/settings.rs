//! The configuration `diverlink run` starts with: a deployment file (`[engine]`, `[mission]`, `[link]`)
//! or the separate engine and mission files, with the command line's link flags over the `[link]`
//! section.

use std::path::PathBuf;

use anyhow::bail;
use diverlink::config::{Config, Deployment, LinkConfig};
use diverlink::fsm::MissionConfig;

use super::Args;

/// What the run was configured with.
#[derive(Debug, Clone)]
pub struct Settings {
    /// The `--config` file, watched for live retuning.
    pub path: Option<PathBuf>,
    /// `--config` is a deployment file (else an engine config).
    pub deployment: bool,
    pub engine: Config,
    pub mission: MissionConfig,
    /// The link: the file's `[link]` with the command line's flags over it.
    pub link: LinkConfig,
    /// The file's `[link]` as read, to tell a reload that changes it.
    file_link: LinkConfig,
}

/// The command-line flag that overrides a `link.` key, for error messages.
pub fn flag_for(key: &str) -> Option<&'static str> {
    Some(match key {
        "link.address" => "--mavlink",
        "link.system_id" => "--system-id",
        "link.target_system" => "--target-system",
        "link.control_hz" => "--control-hz",
        "link.vehicle_timeout_s" => "--vehicle-timeout",
        "link.wait_heartbeat_s" => "--wait-heartbeat",
        "link.heave_dead_zone" => "--heave-dead-zone",
        "link.signing_key" => "--signing-key",
        _ => return None,
    })
}

impl Settings {
    pub fn load(args: &Args) -> anyhow::Result<Settings> {
        let deployment = match &args.config {
            Some(p) => std::fs::read_to_string(p)
                .ok()
                .filter(|text| Deployment::is_deployment_text(text))
                .map(|_| Deployment::from_file(p))
                .transpose()?,
            None => None,
        };
        let (engine, mission, mut link, is_deployment) = match deployment {
            Some(d) => {
                if let Some(m) = &args.mission_config {
                    bail!(
                        "--mission-config {}: the deployment config {} has its own `[mission]` section \
                         (use `[mission] include = \"FILE\"` there instead)",
                        m.display(),
                        args.config.as_ref().map(|p| p.display().to_string()).unwrap_or_default()
                    );
                }
                (d.engine, d.mission, d.link, true)
            }
            None => {
                let mission = match &args.mission_config {
                    Some(p) => MissionConfig::from_file(p)?,
                    None => MissionConfig::default(),
                };
                // A `--decisions` replay runs no engine: its config is not read.
                let engine = if args.decisions.is_some() {
                    Config::default()
                } else {
                    Config::for_engine(args.config.as_deref(), args.bundle.as_deref())?
                };
                (engine, mission, LinkConfig::default(), false)
            }
        };
        let file_link = link.clone();
        let secs = |name: &str, v: f64, max: f64| {
            if v.is_finite() && v >= 0.0 && v <= max {
                Ok(v)
            } else {
                bail!("--{name} must be between 0 and {max} seconds, found {v}")
            }
        };
        if let Some(a) = &args.mavlink {
            link.address = a.clone();
        }
        if let Some(v) = args.system_id {
            link.system_id = v;
        }
        if let Some(v) = args.target_system {
            link.target_system = v;
        }
        if let Some(v) = args.control_hz {
            link.control_hz = v;
        }
        if let Some(v) = args.vehicle_timeout {
            link.vehicle_timeout_s = secs("vehicle-timeout", v, 60.0)?;
        }
        if let Some(v) = args.wait_heartbeat {
            link.wait_heartbeat_s = secs("wait-heartbeat", v, 3600.0)?;
        }
        if args.heave_dead_zone.is_some() {
            link.heave_dead_zone = args.heave_dead_zone;
        }
        if args.signing_key.is_some() {
            link.signing_key = args.signing_key.clone();
        }
        if args.no_arm {
            link.arm = false;
        }
        Ok(Settings {
            path: args.config.clone(),
            deployment: is_deployment,
            engine,
            mission,
            link,
            file_link,
        })
    }

    /// The file read again: the engine config a reload would apply, or why it cannot be applied. A
    /// deployment's `[mission]` and `[link]` must be unchanged: they are not retuned live.
    pub fn reread(&self) -> Result<Config, String> {
        let Some(path) = &self.path else {
            return Err("no --config file".into());
        };
        if !self.deployment {
            return Config::from_file(path).map_err(|e| e.to_string());
        }
        let d = Deployment::from_file(path).map_err(|e| e.to_string())?;
        if d.mission != self.mission {
            return Err(format!(
                "config {}: the `[mission]` section changed; the mission is not retuned during a run \
                 (restart to apply it)",
                path.display()
            ));
        }
        if d.link != self.file_link {
            return Err(format!(
                "config {}: the `[link]` section changed; the link is not reconfigured during a run \
                 (restart to apply it)",
                path.display()
            ));
        }
        Ok(d.engine)
    }
}
