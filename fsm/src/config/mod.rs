//! The mission configuration (TOML): timeouts, gesture acceptance, limits, controller gains and the
//! gesture-to-behaviour mapping. Every field is documented in docs/mission.md with unit, range and default.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::behaviour::Behaviour;
use crate::command::Wrench;
use crate::gesture::Gesture;

mod validate;

/// Why a mission config was rejected; the message names the file or the key.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read mission config {}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("mission config {origin} is not valid TOML for this schema: {source}")]
    Parse {
        origin: String,
        source: Box<toml::de::Error>,
    },
    #[error("mission config: `{key}` {message}")]
    Invalid { key: String, message: String },
}

pub(crate) fn invalid(key: &str, message: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        key: key.to_string(),
        message: message.into(),
    }
}

/// The whole mission config. Missing sections and fields take their defaults; unknown keys are errors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct MissionConfig {
    pub inputs: InputsConfig,
    pub decisions: DecisionsConfig,
    pub stop: StopConfig,
    pub limits: LimitsConfig,
    pub search: SearchConfig,
    pub approach: ApproachConfig,
    pub follow: FollowConfig,
    pub lost: LostConfig,
    pub engaged: EngagedConfig,
    pub motion: MotionConfig,
    /// Overrides of the default gesture-to-behaviour mapping, keyed by gesture name.
    pub gestures: BTreeMap<String, Behaviour>,
}

/// How old an input may be before the mission treats it as missing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InputsConfig {
    pub decision_timeout_s: f64,
    pub diver_timeout_s: f64,
    pub vehicle_timeout_s: f64,
    pub tick_timeout_s: f64,
}

impl Default for InputsConfig {
    fn default() -> Self {
        InputsConfig {
            decision_timeout_s: 1.0,
            diver_timeout_s: 0.5,
            vehicle_timeout_s: 2.0,
            tick_timeout_s: 0.5,
        }
    }
}

/// When a (non-STOP) decision counts as a gesture the mission acts on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DecisionsConfig {
    pub min_confidence: f32,
    pub persistence: u32,
}

impl Default for DecisionsConfig {
    fn default() -> Self {
        DecisionsConfig {
            min_confidence: 0.6,
            persistence: 1,
        }
    }
}

/// STOP's own, faster acceptance, and how a diver's STOP may be lifted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StopConfig {
    pub min_confidence: f32,
    pub persistence: u32,
    /// Gesture that lifts a diver's STOP (back to Engaged, holding); `NONE` = only the operator can.
    pub resume_gesture: Gesture,
}

impl Default for StopConfig {
    fn default() -> Self {
        StopConfig {
            min_confidence: 0.5,
            persistence: 1,
            resume_gesture: Gesture::Okay,
        }
    }
}

/// One value per wrench axis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Axes {
    pub surge: f64,
    pub sway: f64,
    pub heave: f64,
    pub roll: f64,
    pub pitch: f64,
    pub yaw: f64,
}

impl Axes {
    pub fn to_array(self) -> [f64; 6] {
        [self.surge, self.sway, self.heave, self.roll, self.pitch, self.yaw]
    }

    pub fn to_wrench(self) -> Wrench {
        Wrench::from_row_slice(&self.to_array())
    }

    pub(crate) const NAMES: [&'static str; 6] = ["surge", "sway", "heave", "roll", "pitch", "yaw"];
}

/// Saturation, speed cap and rate limits applied to every wrench the mission issues.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LimitsConfig {
    pub speed_cap: f64,
    pub max: Axes,
    pub rate: Axes,
}

impl Default for LimitsConfig {
    fn default() -> Self {
        LimitsConfig {
            speed_cap: 0.5,
            max: Axes {
                surge: 0.5,
                sway: 0.5,
                heave: 0.5,
                roll: 0.0,
                pitch: 0.0,
                yaw: 0.5,
            },
            rate: Axes {
                surge: 0.5,
                sway: 0.5,
                heave: 0.5,
                roll: 1.0,
                pitch: 1.0,
                yaw: 1.0,
            },
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SearchConfig {
    pub yaw_rate: f64,
    pub acquire_count: u32,
    /// A search that finds no diver in this long ends in Stopped (hold; only the operator restarts).
    pub timeout_s: f64,
}

impl Default for SearchConfig {
    fn default() -> Self {
        SearchConfig {
            yaw_rate: 0.15,
            acquire_count: 3,
            timeout_s: 120.0,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ApproachConfig {
    pub engage_size: f64,
    /// An approach that has not reached `engage_size` in this long hands over to Engaged.Awaiting (hold).
    pub timeout_s: f64,
}

impl Default for ApproachConfig {
    fn default() -> Self {
        ApproachConfig {
            engage_size: 0.28,
            timeout_s: 30.0,
        }
    }
}

/// The bounding-box controller used by Approach, ME and Following.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FollowConfig {
    pub target_size: f64,
    pub standoff_size: f64,
    pub kp_surge: f64,
    pub kp_yaw: f64,
    pub kp_heave: f64,
    pub deadzone_surge: f64,
    pub deadzone_yaw: f64,
    pub deadzone_heave: f64,
    pub max_backoff: f64,
    pub give_up_s: f64,
    /// Following ends in Engaged.Awaiting (hold) after this long; the diver must ask again.
    pub max_s: f64,
}

impl Default for FollowConfig {
    fn default() -> Self {
        FollowConfig {
            target_size: 0.30,
            standoff_size: 0.40,
            kp_surge: 1.4,
            kp_yaw: 0.5,
            kp_heave: 0.5,
            deadzone_surge: 0.02,
            deadzone_yaw: 0.03,
            deadzone_heave: 0.05,
            max_backoff: 0.15,
            give_up_s: 2.0,
            max_s: 300.0,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LostConfig {
    pub hold_s: f64,
}

impl Default for LostConfig {
    fn default() -> Self {
        LostConfig { hold_s: 3.0 }
    }
}

/// Gesture mode: which behaviours need a confirming gesture, and how long the mission waits for it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EngagedConfig {
    pub confirm_gesture: Gesture,
    pub confirm: Vec<Behaviour>,
    pub confirm_timeout_s: f64,
}

impl Default for EngagedConfig {
    fn default() -> Self {
        EngagedConfig {
            confirm_gesture: Gesture::Okay,
            confirm: Behaviour::ALL.into_iter().filter(|b| b.moves()).collect(),
            confirm_timeout_s: 5.0,
        }
    }
}

/// Speeds (normalised wrench units) and durations of the gesture-commanded motions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotionConfig {
    pub vertical_speed: f64,
    pub vertical_s: f64,
    pub lateral_speed: f64,
    pub lateral_s: f64,
    pub surge_speed: f64,
    pub surge_s: f64,
    pub turn_rate: f64,
    pub turn_s: f64,
    pub level_s: f64,
    pub me_size: f64,
    pub me_timeout_s: f64,
}

impl Default for MotionConfig {
    fn default() -> Self {
        MotionConfig {
            vertical_speed: 0.4,
            vertical_s: 3.0,
            lateral_speed: 0.3,
            lateral_s: 2.0,
            surge_speed: 0.3,
            surge_s: 2.0,
            turn_rate: 0.3,
            turn_s: 2.0,
            level_s: 5.0,
            me_size: 0.36,
            me_timeout_s: 10.0,
        }
    }
}

/// The documented default mapping (docs/mission.md). STOP is not in it: STOP always stops.
pub fn default_behaviour(g: Gesture) -> Behaviour {
    match g {
        Gesture::Ascend => Behaviour::Ascend,
        Gesture::Descend => Behaviour::Descend,
        Gesture::Left => Behaviour::Left,
        Gesture::Right => Behaviour::Right,
        Gesture::Level => Behaviour::Level,
        Gesture::Me | Gesture::BuddyUp => Behaviour::Approach,
        Gesture::FollowMe => Behaviour::Follow,
        Gesture::You | Gesture::Okay | Gesture::Stop | Gesture::None => Behaviour::Ignore,
    }
}

impl MissionConfig {
    pub fn from_toml_str(s: &str) -> Result<MissionConfig, ConfigError> {
        Self::parse(s, "(string)".to_string())
    }

    pub fn from_file(path: &Path) -> Result<MissionConfig, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path.display().to_string())
    }

    fn parse(s: &str, origin: String) -> Result<MissionConfig, ConfigError> {
        let cfg: MissionConfig = toml::from_str(s).map_err(|e| ConfigError::Parse {
            origin,
            source: Box::new(e),
        })?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// The config as TOML (e.g. to print the default).
    pub fn to_toml_string(&self) -> String {
        // Plain data with string keys: serialisation cannot fail.
        toml::to_string_pretty(self).unwrap_or_default()
    }

    /// The behaviour an accepted gesture maps to (STOP and `None` are never behaviours).
    pub fn behaviour(&self, g: Gesture) -> Behaviour {
        if matches!(g, Gesture::Stop | Gesture::None) {
            return Behaviour::Ignore;
        }
        self.gestures
            .iter()
            .find(|(k, _)| Gesture::parse_name(k) == Some(g))
            .map(|(_, b)| *b)
            .unwrap_or_else(|| default_behaviour(g))
    }

    /// True when this behaviour must be confirmed with `engaged.confirm_gesture` before it starts.
    pub fn needs_confirmation(&self, b: Behaviour) -> bool {
        self.engaged.confirm_gesture != Gesture::None && self.engaged.confirm.contains(&b)
    }
}
