//! One file for a deployment: `[engine]` (the engine config, `Config`), `[mission]` (the mission config,
//! `fsm::MissionConfig`) and `[link]` (the ArduSub link), validated together, cross-section checks
//! included ([`check_chain`]). A section may instead be `include = "FILE"`: the separate engine and
//! mission files stay valid as they are. Every field is documented once in docs/config.md.
//!
//! One place decides when a gesture counts: the engine's `[engine.policy]` fire. The mission's
//! `decisions.*` gate only counted decisions from a source without a policy and is refused here with a
//! migration message; the mission's `stop.min_confidence` and `stop.persistence` remain as checks that
//! the mission acts on every STOP the engine fires.

use std::path::{Path, PathBuf};
use std::time::Duration;

use serde::{Deserialize, Serialize};

use crate::ardusub::{ControlMap, Options};
use crate::fsm::MissionConfig;

use super::{ChainError, Config, check_chain};

/// Why a deployment file was rejected. `key` is the full dotted key (`engine.policy.default.enter`).
#[derive(Debug, thiserror::Error)]
pub enum DeploymentError {
    #[error("cannot read config {}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("config {}: {message}", path.display())]
    Parse { path: PathBuf, message: String },
    #[error("config {}: `{key}` {message}", path.display())]
    Invalid {
        path: PathBuf,
        key: String,
        message: String,
    },
}

impl DeploymentError {
    /// The dotted key the error is about, when it is about one value.
    pub fn key(&self) -> Option<&str> {
        match self {
            DeploymentError::Invalid { key, .. } => Some(key),
            _ => None,
        }
    }
}

/// A `[link]` value the link cannot run with.
#[derive(Debug, Clone, thiserror::Error)]
#[error("`{key}` {message}")]
pub struct LinkConfigError {
    /// The dotted key: `link.control_hz`.
    pub key: String,
    pub message: String,
}

/// The `[link]` section: how `diverlink run` reaches the vehicle (docs/ardusub.md for the link itself).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkConfig {
    /// MAVLink address: `udpin:0.0.0.0:14550`, `udpout:HOST:PORT` or `tcpout:HOST:PORT`.
    pub address: String,
    /// Our system id (the vehicle's SYSID_MYGCS / MAV_GCS_SYSID).
    pub system_id: u8,
    /// The vehicle's system id (SYSID_THISMAV).
    pub target_system: u8,
    /// MANUAL_CONTROL rate, 10 to 20 Hz.
    pub control_hz: f64,
    /// Seconds of vehicle silence that count as link loss.
    pub vehicle_timeout_s: f64,
    /// Seconds to wait for the vehicle's first HEARTBEAT.
    pub wait_heartbeat_s: f64,
    /// Arm on start and disarm on exit; false: the pilot arms.
    pub arm: bool,
    /// A fixed ALT_HOLD throttle dead zone in z units instead of the one derived from the vehicle.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub heave_dead_zone: Option<i16>,
    /// MAVLink 2 signing key file (relative paths are relative to the config file).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub signing_key: Option<PathBuf>,
}

impl Default for LinkConfig {
    fn default() -> Self {
        LinkConfig {
            address: "udpin:0.0.0.0:14550".into(),
            system_id: 255,
            target_system: 1,
            control_hz: 10.0,
            vehicle_timeout_s: 3.0,
            wait_heartbeat_s: 30.0,
            arm: true,
            heave_dead_zone: None,
            signing_key: None,
        }
    }
}

impl LinkConfig {
    /// The link options this section asks for, validated; errors name the `link.` key.
    pub fn options(&self) -> Result<Options, LinkConfigError> {
        let secs = |key: &str, v: f64, max: f64| {
            if v.is_finite() && v >= 0.0 && v <= max {
                Ok(Duration::from_secs_f64(v))
            } else {
                Err(LinkConfigError {
                    key: format!("link.{key}"),
                    message: format!("must be between 0 and {max} seconds, found {v}"),
                })
            }
        };
        secs("wait_heartbeat_s", self.wait_heartbeat_s, 3600.0)?;
        let opts = Options {
            system_id: self.system_id,
            target_system: self.target_system,
            control_hz: self.control_hz,
            vehicle_timeout: secs("vehicle_timeout_s", self.vehicle_timeout_s, 60.0)?,
            signing_key: self.signing_key.clone(),
            control: ControlMap {
                heave_dead_zone: self.heave_dead_zone,
                ..ControlMap::default()
            },
            ..Options::default()
        };
        opts.validate().map_err(|e| match e {
            crate::ardusub::LinkError::Option { field, reason } => {
                let key = match field {
                    "vehicle_timeout" => "vehicle_timeout_s",
                    f => f,
                };
                LinkConfigError {
                    key: format!("link.{key}"),
                    message: reason,
                }
            }
            other => LinkConfigError {
                key: "link".to_string(),
                message: other.to_string(),
            },
        })?;
        Ok(opts)
    }
}

/// A whole deployment: engine, mission and link, checked together.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Deployment {
    pub engine: Config,
    pub mission: MissionConfig,
    pub link: LinkConfig,
}

const SECTIONS: [&str; 3] = ["engine", "mission", "link"];

impl Deployment {
    /// Is this TOML text a deployment file (only `[engine]`, `[mission]`, `[link]` at the top) rather
    /// than a plain engine config? Unparsable text is neither: the caller's loader reports it.
    pub fn is_deployment_text(text: &str) -> bool {
        text.parse::<toml::Table>()
            .is_ok_and(|t| !t.is_empty() && t.keys().all(|k| SECTIONS.contains(&k.as_str())))
    }

    /// Read, parse and validate a deployment file; includes are read relative to its folder.
    pub fn from_file(path: &Path) -> Result<Deployment, DeploymentError> {
        let text = std::fs::read_to_string(path).map_err(|source| DeploymentError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_toml_str(&text, path)
    }

    /// Parse and validate `text`, read from `path` (named in errors, the base of includes).
    pub fn from_toml_str(text: &str, path: &Path) -> Result<Deployment, DeploymentError> {
        let parse = |message: String| DeploymentError::Parse {
            path: path.to_path_buf(),
            message,
        };
        let invalid = |key: String, message: String| DeploymentError::Invalid {
            path: path.to_path_buf(),
            key,
            message,
        };
        let mut table: toml::Table = text.parse().map_err(|e: toml::de::Error| parse(e.to_string()))?;
        if let Some(k) = table.keys().find(|k| !SECTIONS.contains(&k.as_str())) {
            return Err(invalid(
                k.clone(),
                "is not a section of a deployment config; expected `engine`, `mission` or `link`".into(),
            ));
        }
        let base = path.parent().unwrap_or(Path::new("."));
        let mut section = |name: &str| -> Result<(toml::Table, String), DeploymentError> {
            let t = match table.remove(name) {
                None => toml::Table::new(),
                Some(toml::Value::Table(t)) => t,
                Some(_) => return Err(invalid(name.into(), "must be a table (`[section]`)".into())),
            };
            let Some(inc) = t.get("include") else {
                return Ok((t, name.to_string()));
            };
            let key = format!("{name}.include");
            let Some(file) = inc.as_str() else {
                return Err(invalid(key, "must be a file path (a string)".into()));
            };
            if t.len() > 1 {
                return Err(invalid(
                    key,
                    "stands for the whole section: move the section's other keys into the included file"
                        .into(),
                ));
            }
            let p = base.join(file);
            let text = std::fs::read_to_string(&p).map_err(|source| DeploymentError::Io {
                path: p.clone(),
                source,
            })?;
            let t = text.parse::<toml::Table>().map_err(|e| DeploymentError::Parse {
                path: p.clone(),
                message: e.to_string(),
            })?;
            Ok((t, format!("{name} (included from {})", p.display())))
        };
        let (engine, engine_at) = section("engine")?;
        let (mission, mission_at) = section("mission")?;
        let (link, _) = section("link")?;

        if let Some(d) = mission.get("decisions") {
            let keys = d
                .as_table()
                .map(|t| t.keys().cloned().collect::<Vec<_>>().join(", "))
                .unwrap_or_default();
            return Err(invalid(
                "mission.decisions".into(),
                format!(
                    "({keys}) is no longer read in a deployment config ({mission_at}): the engine's fire \
                     (`engine.policy`: enter, margin, hold, refractory_s) alone decides when a gesture \
                     counts. Delete the section, and move a stricter threshold into `engine.policy` \
                     (docs/config.md, \"One place decides when a gesture counts\")"
                ),
            ));
        }
        let engine_cfg: Config = engine
            .try_into()
            .map_err(|e: toml::de::Error| invalid(format!("{engine_at}"), e.message().to_string()))?;
        engine_cfg.validate().map_err(|e| match e {
            super::ConfigError::Invalid { key, message, .. } => invalid(format!("engine.{key}"), message),
            other => parse(other.to_string()),
        })?;
        let mission_cfg: MissionConfig = mission
            .try_into()
            .map_err(|e: toml::de::Error| invalid(format!("{mission_at}"), e.message().to_string()))?;
        mission_cfg.validate().map_err(|e| match e {
            crate::fsm::ConfigError::Invalid { key, message } => invalid(format!("mission.{key}"), message),
            other => parse(other.to_string()),
        })?;
        let mut link_cfg: LinkConfig = link
            .try_into()
            .map_err(|e: toml::de::Error| invalid("link".into(), e.message().to_string()))?;
        if let Some(k) = &link_cfg.signing_key {
            link_cfg.signing_key = Some(base.join(k));
        }
        link_cfg.options().map_err(|e| invalid(e.key, e.message))?;
        let d = Deployment {
            engine: engine_cfg,
            mission: mission_cfg,
            link: link_cfg,
        };
        d.check().map_err(|e| match e {
            ChainError::Engine(e) => parse(e.to_string()),
            ChainError::StopThreshold { ref enter_key, .. } => {
                invalid(format!("engine.{enter_key}"), format!("{e}"))
            }
            ChainError::StopPersistence { .. } => invalid("mission.stop.persistence".into(), e.to_string()),
        })?;
        Ok(d)
    }

    /// The checks across sections: the mission acts on every STOP the engine fires.
    pub fn check(&self) -> Result<(), ChainError> {
        check_chain(&self.engine, &self.mission)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(text: &str) -> Result<Deployment, DeploymentError> {
        Deployment::from_toml_str(text, Path::new("deploy.toml"))
    }

    fn key(text: &str) -> String {
        load(text).unwrap_err().key().unwrap_or("<none>").to_string()
    }

    #[test]
    fn an_empty_file_is_the_defaults_and_sections_fill_their_parts() {
        assert_eq!(load("").unwrap(), Deployment::default());
        let d = load(
            "[engine.policy.default]\nhold = 5\n[mission.follow]\nkp_yaw = 0.3\n\
             [link]\naddress = \"udpout:10.0.0.2:14550\"\n",
        )
        .unwrap();
        assert_eq!(d.engine.policy.default.hold, 5);
        assert_eq!(d.link.address, "udpout:10.0.0.2:14550");
        assert!(Deployment::is_deployment_text("[link]\narm = false\n"));
        assert!(!Deployment::is_deployment_text("[policy.default]\nhold = 5\n"));
    }

    #[test]
    fn errors_name_the_full_dotted_key() {
        assert_eq!(key("[engine.window]\nstride = 0\n"), "engine.window.stride");
        assert_eq!(key("[link]\ncontrol_hz = 50.0\n"), "link.control_hz");
        assert_eq!(key("[link]\nvehicle_timeout_s = -1.0\n"), "link.vehicle_timeout_s");
        assert_eq!(key("[radio]\nx = 1\n"), "radio");
        let e = load("[engine.window]\nstide = 3\n").unwrap_err();
        assert!(e.to_string().contains("stide") && e.to_string().contains("engine"), "{e}");
        // Across sections: the mission would drop a STOP the engine fires.
        assert_eq!(
            key("[engine.policy.class.STOP]\nenter = 0.3\nexit = 0.2\n"),
            "engine.policy.class.STOP.enter"
        );
        assert_eq!(key("[mission.stop]\npersistence = 2\n[mission.decisions]\n"), "mission.decisions");
    }

    #[test]
    fn the_mission_decisions_gate_is_refused_with_a_migration_message() {
        let e = load("[mission.decisions]\nmin_confidence = 0.7\n").unwrap_err();
        let msg = e.to_string();
        assert_eq!(e.key(), Some("mission.decisions"));
        assert!(msg.contains("min_confidence") && msg.contains("engine.policy"), "{msg}");
    }

    #[test]
    fn sections_may_be_included_files() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("engine.toml"), "[policy.default]\nhold = 6\n").unwrap();
        std::fs::write(dir.path().join("mission.toml"), "[follow]\nkp_yaw = 0.3\n").unwrap();
        let main = dir.path().join("deploy.toml");
        std::fs::write(
            &main,
            "[engine]\ninclude = \"engine.toml\"\n[mission]\ninclude = \"mission.toml\"\n",
        )
        .unwrap();
        let d = Deployment::from_file(&main).unwrap();
        assert_eq!(d.engine.policy.default.hold, 6);
        std::fs::write(&main, "[engine]\ninclude = \"engine.toml\"\nkinds = {}\n").unwrap();
        assert_eq!(
            Deployment::from_file(&main).unwrap_err().key(),
            Some("engine.include")
        );
        std::fs::write(dir.path().join("mission.toml"), "[decisions]\npersistence = 2\n").unwrap();
        std::fs::write(&main, "[mission]\ninclude = \"mission.toml\"\n").unwrap();
        let e = Deployment::from_file(&main).unwrap_err();
        assert!(e.to_string().contains("included from"), "{e}");
    }

    /// Every leaf key of a section's defaults, dotted from the section.
    fn keys(v: &toml::Value, prefix: &str, out: &mut Vec<String>) {
        if let toml::Value::Table(t) = v {
            for (k, v) in t {
                let path = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                match v {
                    toml::Value::Table(_) => keys(v, &path, out),
                    _ => out.push(path),
                }
            }
        }
    }

    #[test]
    fn every_field_is_documented() {
        let config_md = include_str!("../../docs/config.md");
        let mission_md = include_str!("../../docs/mission.md");
        let mut engine = Vec::new();
        keys(&toml::Value::try_from(Config::default()).unwrap(), "", &mut engine);
        let mut link = Vec::new();
        keys(&toml::Value::try_from(LinkConfig::default()).unwrap(), "", &mut link);
        // Fields absent by default.
        engine.extend(["calibration.sttr_temperature", "calibration.mlp_temperature"].map(String::from));
        link.extend(["heave_dead_zone", "signing_key"].map(String::from));
        for k in engine.iter().chain(&link) {
            // The engine tables list a field by its last part under its section's heading; per-class
            // tables ([policy.class.STOP], [kinds]) are documented once as the class entries.
            if k.starts_with("policy.class.") || k.starts_with("kinds.") {
                continue;
            }
            let field = k.rsplit('.').next().unwrap();
            assert!(config_md.contains(&format!("| `{field}` |")), "docs/config.md lacks `{k}`");
        }
        let mut mission = Vec::new();
        keys(&toml::Value::try_from(MissionConfig::default()).unwrap(), "", &mut mission);
        for k in &mission {
            assert!(mission_md.contains(&format!("`{k}`")), "docs/mission.md lacks `{k}`");
        }
    }
}
