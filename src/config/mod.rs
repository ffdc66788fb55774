//! Engine configuration (TOML): windows, stream limits, calibration, fusion weights, decision thresholds
//! and the class-kind table. Validated on load; every field is documented in `docs/config.md`.
//!
//! Every section and field may be omitted (it takes its default), but unknown keys, wrong types,
//! out-of-range values and thresholds that can never fire are errors naming the key.

pub(crate) mod chain;
mod deployment;
mod validate;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::SystemTime;

use serde::{Deserialize, Serialize};

use crate::gesture::{Gesture, Kind};

pub use chain::{ChainError, check_chain};
pub use deployment::{Deployment, DeploymentError, LinkConfig, LinkConfigError};
pub use validate::Resolved;

/// Name of the tuned config inside a model bundle.
pub const BUNDLE_CONFIG_FILE: &str = "engine.toml";

/// Why a configuration was rejected. `key` is the dotted TOML path of the offending value.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read config {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("config{at}: {message}", at = at(.path))]
    Parse { path: Option<PathBuf>, message: String },
    #[error("config{at}: `{key}` {message}", at = at(.path))]
    Invalid {
        path: Option<PathBuf>,
        key: String,
        message: String,
    },
}

fn at(path: &Option<PathBuf>) -> String {
    path.as_ref()
        .map(|p| format!(" {}", p.display()))
        .unwrap_or_default()
}

impl ConfigError {
    pub(crate) fn invalid(key: impl Into<String>, message: impl Into<String>) -> ConfigError {
        ConfigError::Invalid {
            path: None,
            key: key.into(),
            message: message.into(),
        }
    }

    fn with_path(self, p: &Path) -> ConfigError {
        match self {
            ConfigError::Parse { message, .. } => ConfigError::Parse {
                path: Some(p.to_path_buf()),
                message,
            },
            ConfigError::Invalid { key, message, .. } => ConfigError::Invalid {
                path: Some(p.to_path_buf()),
                key,
                message,
            },
            e => e,
        }
    }

    /// The dotted key the error is about, when it is about one value.
    pub fn key(&self) -> Option<&str> {
        match self {
            ConfigError::Invalid { key, .. } => Some(key),
            _ => None,
        }
    }
}

/// The whole engine configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    pub window: WindowConfig,
    pub stream: StreamConfig,
    pub calibration: CalibrationConfig,
    pub fusion: FusionConfig,
    pub gate: GateConfig,
    pub policy: PolicyConfig,
    /// Class name -> `static` | `dynamic`. Classes left out keep their default kind.
    pub kinds: BTreeMap<String, Kind>,
}

/// The rolling window the ST-TR sees.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WindowConfig {
    /// Frames per ST-TR window; must equal the bundle's window length.
    pub len: usize,
    /// Frames between two decision steps (ST-TR runs); 1 = every frame.
    pub stride: usize,
    /// Frames that must have arrived since the start (or a reset) before the first step; the rest of
    /// the window is padded with empty frames.
    pub min_frames: usize,
}

/// Stream health: gaps, stalls.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StreamConfig {
    /// Seconds without a frame after which the engine reports a stalled stream (no decision).
    pub stall_after_s: f64,
    /// A gap between two frames longer than this (seconds) empties the window: frames from before it no
    /// longer describe the same gesture.
    pub reset_after_gap_s: f64,
    /// Give each detected hand to the side whose pose wrist it is at, where the detector named it for
    /// the other (`keypoints::handedness`).
    pub hands_by_pose: bool,
}

/// Temperatures dividing each model's logits before the softmax. Absent: the bundle's fitted value.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CalibrationConfig {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sttr_temperature: Option<f32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mlp_temperature: Option<f32>,
}

/// How the two recognisers' probabilities are combined.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FusionMethod {
    /// Log-linear pool with kind-, confidence- and coverage-dependent weights (docs/arbiter.md).
    KindAware,
    /// The ST-TR alone.
    SttrOnly,
    /// The MLP alone (pooled over the span).
    MlpOnly,
    /// Plain average of the two distributions.
    Average,
    /// The distribution of whichever model has the higher top probability.
    MaxConfidence,
}

impl FusionMethod {
    pub const ALL: [FusionMethod; 5] = [
        FusionMethod::KindAware,
        FusionMethod::SttrOnly,
        FusionMethod::MlpOnly,
        FusionMethod::Average,
        FusionMethod::MaxConfidence,
    ];

    pub fn name(self) -> &'static str {
        match self {
            FusionMethod::KindAware => "kind_aware",
            FusionMethod::SttrOnly => "sttr_only",
            FusionMethod::MlpOnly => "mlp_only",
            FusionMethod::Average => "average",
            FusionMethod::MaxConfidence => "max_confidence",
        }
    }
}

/// How a model's confidence is measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ConfidenceMeasure {
    /// The top probability.
    MaxProb,
    /// 1 - H(p) / ln K (1 for a one-hot distribution, 0 for a uniform one).
    Entropy,
}

/// How the MLP's per-frame distributions are pooled over the span.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Pool {
    /// Arithmetic mean of the probabilities.
    Mean,
    /// Normalised geometric mean (mean of log probabilities).
    LogMean,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FusionConfig {
    pub method: FusionMethod,
    pub confidence: ConfidenceMeasure,
    /// Prior share of the ST-TR in the pool for static classes (the MLP gets the rest).
    pub sttr_weight_static: f32,
    /// Prior share of the ST-TR in the pool for dynamic classes.
    pub sttr_weight_dynamic: f32,
    /// Exponent on each model's confidence in its weight (0 = ignore confidence).
    pub confidence_power: f32,
    /// Exponent on each model's coverage in its weight (0 = ignore coverage).
    pub coverage_power: f32,
    /// Most recent frames whose MLP outputs are pooled.
    pub mlp_span: usize,
    /// Fewest usable frames (a hand present) in the span for the MLP to have a say.
    pub mlp_min_usable: usize,
    pub mlp_pool: Pool,
    /// Each frame's MLP logits are averaged with those of its mirror image (the other hand; LEFT and
    /// RIGHT exchanged back): two looks at one hand shape, for an MLP trained on few divers.
    pub mlp_mirror: bool,
}

/// What the two recognisers must show together before a gesture other than STOP may become a
/// candidate, besides its fused probability, and the two places STOP is held back: both hands at the
/// hips and (opt in) a moving hand (docs/arbiter.md, "Joint rejection"). A gesture that fails is held
/// back: its fused probability is set to 0 before the policy sees it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GateConfig {
    /// Share of the window that must have arrived since the stream's start or the last reset (a gap
    /// longer than `stream.reset_after_gap_s`) before the ST-TR has a say: the rest would be padding.
    /// Until then the MLP decides alone. Applies to every class.
    pub sttr_min_fill: f32,
    /// Share of the window's frames that must be real (with any keypoints: not detection gaps) for the
    /// ST-TR to have a say. Applies to every class.
    pub sttr_min_real: f32,
    /// Body-centred wrist motion over the window (root mean square spread, in body lengths) a dynamic
    /// gesture needs; camera motion and a diver drifting as a whole do not count. 0 turns it off.
    pub dynamic_min_motion: f32,
    /// A dynamic gesture needs the ST-TR to have spoken and to rank it first.
    pub dynamic_needs_sttr: bool,
    /// Dynamic gestures that also have a held form (BUDDY_UP's "fingers pressed together"): one of these
    /// passes the moving-arm rule (`dynamic_min_motion`) when the MLP ranks it first too, the hand shape
    /// standing in for the movement (the ST-TR's first rank is still needed). Gesture names; a static
    /// one is moot (it has no moving-arm rule); empty turns it off.
    pub held_dynamic: Vec<String>,
    /// A static gesture other than STOP needs the MLP to have had its say (`fusion.mlp_min_usable`
    /// frames with a hand in its span) and to rank it first: the hand shape.
    pub static_needs_mlp: bool,
    /// A static gesture other than STOP is held back while the MLP gives it less than this probability
    /// (pooled over its span): the log-linear pool lets a sure ST-TR carry a class the hand shape barely
    /// supports. 0 turns it off.
    pub static_min_mlp: f32,
    /// A static gesture other than STOP is held back when the ST-TR puts more than this on `None` and
    /// the dynamic classes together: the window says no held sign. 1 turns it off.
    pub static_sttr_veto: f32,
    /// Every gesture but STOP is held back while the body's facing ratio (shoulder width over torso
    /// length as the camera sees it) varies over the window by more than this factor (90th over 10th
    /// percentile): the diver is turning, as in swimming. 0 turns it off.
    pub max_turn: f32,
    /// A static gesture other than STOP is held back while the raised hand's hold motion over the last
    /// third of a second (`engine::hold`, body lengths) is above this: the hand is moving, not held.
    /// 0 turns it off.
    pub static_max_hold_motion: f32,
    /// The same for STOP (0 turns it off): STOP is held back only while the raised hand moves by more
    /// than this, and fires as before once it is held still.
    pub stop_max_hold_motion: f32,
    /// ME is held back while the raised hand's index fingertip is more than this far above the shoulder
    /// line (body lengths, `engine::hold`): ME is given at the chest, a hand up at the face is at the
    /// mask or the nose. 0 turns it off.
    pub me_tip_max_above: f32,
    /// ME is held back while that fingertip is more than this far below the shoulder line: a hand at
    /// the belt or the hips is resting or swimming, not pointing at the chest. 0 turns it off.
    pub me_tip_max_below: f32,
    /// ME is held back while the raised hand's index fingertip reaches less than this far from the
    /// wrist, in knuckle distances (`engine::hold`: about 1.9 straight, under 1 in a fist): ME points at
    /// the chest or lays an open hand on it, a fist at the chest is "low on air". 0 turns it off.
    pub me_min_index_reach: f32,
    /// STOP is held back while both hands are measured and neither index fingertip came higher than
    /// this below the shoulder line over the last third of a second (body lengths, `engine::hold`; the
    /// hips are about 1 below it): STOP is a raised hand, hands down at the hips hang, rest or swim.
    /// 0 turns it off.
    pub stop_tip_max_below: f32,
}

/// Decision thresholds for one class.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClassPolicy {
    /// Fused probability needed to become a candidate.
    pub enter: f32,
    /// Fused probability below which an active gesture is released (hysteresis; below `enter`).
    pub exit: f32,
    /// Lead over the runner-up class needed to become a candidate.
    pub margin: f32,
    /// Consecutive candidate steps before the gesture fires.
    pub hold: u32,
    /// Seconds a gesture must have been quiet (below `exit`, not active) since it was last engaged before
    /// it may fire again: one fire per showing. Not used for STOP, which fires whenever it is held.
    pub refractory_s: f64,
}

/// A per-class override: fields left out keep `policy.default`'s values.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClassPolicyPatch {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub enter: Option<f32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub exit: Option<f32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub margin: Option<f32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hold: Option<u32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub refractory_s: Option<f64>,
}

impl ClassPolicyPatch {
    pub fn apply(&self, base: ClassPolicy) -> ClassPolicy {
        ClassPolicy {
            enter: self.enter.unwrap_or(base.enter),
            exit: self.exit.unwrap_or(base.exit),
            margin: self.margin.unwrap_or(base.margin),
            hold: self.hold.unwrap_or(base.hold),
            refractory_s: self.refractory_s.unwrap_or(base.refractory_s),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PolicyConfig {
    pub default: ClassPolicy,
    /// Class name -> override (e.g. faster settings for STOP).
    pub class: BTreeMap<String, ClassPolicyPatch>,
}

impl Default for WindowConfig {
    fn default() -> Self {
        WindowConfig {
            len: 60,
            stride: 1,
            min_frames: 20,
        }
    }
}

impl Default for StreamConfig {
    fn default() -> Self {
        StreamConfig {
            stall_after_s: 0.5,
            reset_after_gap_s: 1.0,
            hands_by_pose: true,
        }
    }
}

// The built-in fusion and gate are the ones the shipped bundle runs with (its engine.toml), so that a
// bundle fresh from `diverlink train`, which has no engine.toml, is as quiet between signals: on
// validation recordings of the training families the previous built-in values (MLP weight 0.65 with
// confidence and coverage powers, hold 4, margin 0.2) fired 29 times as often in idle time. The policy
// stays the patient one (0.6, 12 steps) that the shipped engine.toml had before its own was tuned for its
// bundle (0.8, 4 steps): for a bundle never tuned, trained on clips alone, the shorter showing bought
// latency on validation recordings but no quiet (docs/arbiter.md, "Built-in defaults"). The ST-TR's share
// of the dynamic classes is 0.7, not the 0.3 of before the joint rejection: with the gate asking every
// dynamic sign for the ST-TR's first rank and a moving arm, the MLP's one-frame view no longer has to
// hold the ST-TR back, and at 0.3 it outvoted a window the ST-TR had right (FOLLOW_ME read as RIGHT or
// ME from single frames); measured in docs/arbiter.md, "The ST-TR's share of dynamic signs". The MLP
// is pooled over 15 frames, not the shipped bundle's 5: an MLP trained on a few divers' clips alone
// names the wrong hand shape in a third of a held sign's frames (OKAY's ring read as STOP's flat hand),
// and five frames of it fired STOP inside OKAY; the shipped bundle's MLP, trained on many divers, lost
// signs at 15 (docs/arbiter.md, "The MLP's span for a bundle trained on clips alone").
impl Default for FusionConfig {
    fn default() -> Self {
        FusionConfig {
            method: FusionMethod::KindAware,
            confidence: ConfidenceMeasure::MaxProb,
            sttr_weight_static: 0.1,
            sttr_weight_dynamic: 0.7,
            confidence_power: 0.0,
            coverage_power: 0.0,
            mlp_span: 15,
            mlp_min_usable: 3,
            mlp_pool: Pool::Mean,
            mlp_mirror: true,
        }
    }
}

impl Default for GateConfig {
    fn default() -> Self {
        GateConfig {
            sttr_min_fill: 1.0,
            sttr_min_real: 0.5,
            dynamic_min_motion: 0.25,
            dynamic_needs_sttr: true,
            held_dynamic: vec!["BUDDY_UP".to_string()],
            static_needs_mlp: true,
            static_min_mlp: 0.3,
            static_sttr_veto: 0.95,
            max_turn: 2.0,
            static_max_hold_motion: 0.15,
            stop_max_hold_motion: 0.0,
            me_tip_max_above: 0.3,
            me_tip_max_below: 1.15,
            me_min_index_reach: 1.2,
            stop_tip_max_below: 1.3,
        }
    }
}

impl Default for ClassPolicy {
    fn default() -> Self {
        ClassPolicy {
            enter: 0.6,
            exit: 0.36,
            margin: 0.05,
            hold: 12,
            refractory_s: 2.0,
        }
    }
}

impl Default for PolicyConfig {
    fn default() -> Self {
        // STOP is the safety gesture: it fires sooner (and, level-triggered, whenever it is held).
        let stop = ClassPolicyPatch {
            enter: Some(0.5),
            exit: Some(0.3),
            hold: Some(6),
            ..ClassPolicyPatch::default()
        };
        PolicyConfig {
            default: ClassPolicy::default(),
            class: BTreeMap::from([("STOP".to_string(), stop)]),
        }
    }
}

impl Default for Config {
    fn default() -> Self {
        Config {
            window: WindowConfig::default(),
            stream: StreamConfig::default(),
            calibration: CalibrationConfig::default(),
            fusion: FusionConfig::default(),
            gate: GateConfig::default(),
            policy: PolicyConfig::default(),
            kinds: Gesture::SDG11
                .iter()
                .map(|g| (g.name().to_string(), g.default_kind()))
                .collect(),
        }
    }
}

impl Config {
    /// Parse and validate TOML text.
    pub fn from_toml_str(s: &str) -> Result<Config, ConfigError> {
        let config: Config = toml::from_str(s).map_err(|e| ConfigError::Parse {
            path: None,
            message: e.to_string(),
        })?;
        config.validate()?;
        Ok(config)
    }

    /// Read, parse and validate a TOML file.
    pub fn from_file(p: &Path) -> Result<Config, ConfigError> {
        let text = std::fs::read_to_string(p).map_err(|source| ConfigError::Io {
            path: p.to_path_buf(),
            source,
        })?;
        Self::from_toml_str(&text).map_err(|e| e.with_path(p))
    }

    /// The config shipped in a bundle directory (`<dir>/engine.toml`), or the built-in default when the
    /// bundle has none. A present but invalid file is an error, never silently replaced.
    pub fn for_bundle_dir(dir: &Path) -> Result<Config, ConfigError> {
        let p = dir.join(BUNDLE_CONFIG_FILE);
        if p.exists() {
            Self::from_file(&p)
        } else {
            Ok(Config::default())
        }
    }

    /// The config an engine runs with: the file `config` when given, else the tuned config of the bundle
    /// directory `bundle` (default: the default bundle), else the built-in default.
    pub fn for_engine(config: Option<&Path>, bundle: Option<&Path>) -> Result<Config, ConfigError> {
        match (config, bundle) {
            (Some(p), _) => Self::from_file(p),
            (None, Some(dir)) => Self::for_bundle_dir(dir),
            (None, None) => Self::for_bundle_dir(&crate::default_bundle_dir()),
        }
    }

    /// The config tuned for a bundle: `<bundle>/engine.toml` or the built-in default.
    pub fn for_bundle(b: &crate::recognisers::Bundle) -> Result<Config, ConfigError> {
        Self::for_bundle_dir(&b.dir)
    }

    /// The TOML text of this config (stable key order).
    pub fn to_toml_string(&self) -> String {
        toml::to_string_pretty(self).expect("config serialises: all maps have string keys")
    }

    /// Check every value; `Ok` means the engine can run it and every class threshold can fire.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.resolve().map(|_| ())
    }

    /// Validate and resolve per-class tables (policy and kind by class index).
    pub fn resolve(&self) -> Result<Resolved, ConfigError> {
        validate::resolve(self)
    }
}

/// Watches a config file by polling its modification time; the engine's owner calls
/// [`ConfigWatcher::poll`] now and then and hands a new config to `Engine::set_config`.
#[derive(Debug)]
pub struct ConfigWatcher {
    path: PathBuf,
    seen: Option<SystemTime>,
}

impl ConfigWatcher {
    /// Start watching; the file's current version counts as seen.
    pub fn new(path: &Path) -> ConfigWatcher {
        let seen = std::fs::metadata(path).and_then(|m| m.modified()).ok();
        ConfigWatcher {
            path: path.to_path_buf(),
            seen,
        }
    }

    /// `Some(result)` when the file changed since the last poll: the new config or why it is invalid
    /// (the caller keeps its current config then). `None` when unchanged or unreadable.
    pub fn poll(&mut self) -> Option<Result<Config, ConfigError>> {
        self.changed().then(|| Config::from_file(&self.path))
    }

    /// True once per change of the file's modification time (for files that are not engine configs
    /// alone, such as a [`Deployment`]); false when unchanged or unreadable.
    pub fn changed(&mut self) -> bool {
        let Some(modified) = std::fs::metadata(&self.path).and_then(|m| m.modified()).ok() else {
            return false;
        };
        if self.seen == Some(modified) {
            return false;
        }
        self.seen = Some(modified);
        true
    }
}
