//! Where a session's decisions come from: the arbitration engine on the keypoints, or a decision file
//! replayed in time (no models: tests, demos, a recorded run replayed against a vehicle).

use std::path::Path;

use serde::Serialize;

use crate::config::{Config, ConfigError};
use crate::decision_file::DecisionFile;
use crate::default_bundle_dir;
use crate::engine::{Decision, Engine, EngineStats};
use crate::keypoints::Layout;
use crate::recognisers::Bundle;
use crate::{Frame, Gesture};

use super::SessionError;

/// One decision as the session hands it to the mission and reports it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Decided {
    pub t: f64,
    pub gesture: Gesture,
    pub confidence: f32,
    /// True on the step the engine fires a command (always false from a source without a decision
    /// policy: [`DecisionSource::fires`]).
    pub fired: bool,
    /// The stream stalled (no usable keypoints): the mission hears `NoDecision`.
    pub stalled: bool,
    /// The recognisers' own votes, for the log (engine only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub detail: Option<serde_json::Value>,
    /// The (ST-TR, MLP) top classes and probabilities, for overlays (engine only).
    #[serde(skip)]
    pub votes: Option<[(Gesture, f32); 2]>,
}

/// A source of decisions. Implemented by [`EngineSource`] and [`FileSource`]; an integrator with a
/// recogniser of their own implements it too.
pub trait DecisionSource {
    /// A frame at time `t` (seconds on the session's clock).
    fn push(&mut self, frame: &Frame, t: f64) -> Result<Option<Decided>, SessionError>;
    /// Time passes with no frame (a live source is late, or the source has ended).
    fn tick(&mut self, t: f64) -> Option<Decided>;
    /// One line saying what decides (for the log's `start`).
    fn describe(&self) -> String;
    /// Counters for the end of a log.
    fn stats(&self) -> Option<serde_json::Value> {
        None
    }
    /// The keypoint layout the source expects (None: any).
    fn layout(&self) -> Option<Layout> {
        None
    }
    /// True when the source has a decision policy, so that [`Decided::fired`] is its verdict and the
    /// mission acts on a gesture other than STOP exactly on a fire; false (a decision file) leaves
    /// counting to the mission's own gate (`decisions.*`, docs/mission.md).
    fn fires(&self) -> bool {
        false
    }
    /// The engine configuration this source runs with, when it runs one.
    fn engine_config(&self) -> Option<&Config> {
        None
    }
    /// Swap the engine configuration between two steps (live retuning). A source without an engine has
    /// nothing to retune and accepts any valid config unchanged.
    fn set_engine_config(&mut self, cfg: Config) -> Result<(), ConfigError> {
        cfg.validate()
    }
}

/// Decisions from a decision file ([`DecisionFile`]), repeated on every frame between one line's `t`
/// and the next, as the engine decides on every frame.
pub struct FileSource {
    file: DecisionFile,
    path: String,
}

impl FileSource {
    pub fn open(path: &Path) -> Result<FileSource, SessionError> {
        Ok(FileSource::new(
            DecisionFile::read(path)?,
            &path.display().to_string(),
        ))
    }

    /// A decision file already read; `origin` names it in [`DecisionSource::describe`].
    pub fn new(file: DecisionFile, origin: &str) -> FileSource {
        FileSource {
            file,
            path: origin.to_string(),
        }
    }

    fn at(&self, t: f64) -> Option<Decided> {
        let d = self.file.at(t)?;
        Some(Decided {
            t,
            gesture: d.gesture,
            confidence: d.confidence,
            fired: false,
            stalled: d.stalled,
            detail: None,
            votes: None,
        })
    }
}

impl DecisionSource for FileSource {
    fn push(&mut self, _frame: &Frame, t: f64) -> Result<Option<Decided>, SessionError> {
        Ok(self.at(t))
    }

    /// Past the last frame the file has nothing more to say, like an engine with no input.
    fn tick(&mut self, _t: f64) -> Option<Decided> {
        None
    }

    fn describe(&self) -> String {
        format!("decision file {}", self.path)
    }
}

/// The arbitration engine on the keypoints themselves.
pub struct EngineSource {
    engine: Engine,
    about: String,
    layout: Layout,
}

impl EngineSource {
    /// The engine on the bundle at `bundle` (default: the default bundle) with `cfg` (see
    /// [`Config::for_engine`]).
    pub fn open(bundle: Option<&Path>, cfg: Config) -> Result<EngineSource, SessionError> {
        let dir = bundle.map(Path::to_path_buf).unwrap_or_else(default_bundle_dir);
        let b = Bundle::load(&dir).map_err(|source| SessionError::Bundle {
            dir: dir.clone(),
            source: Box::new(source),
        })?;
        let engine = Engine::new(&b, cfg).map_err(|source| SessionError::EngineBuild {
            dir: dir.clone(),
            source: Box::new(source),
        })?;
        let hash = b.hash();
        let about = format!(
            "engine on bundle {} ({})",
            dir.display(),
            &hash[..hash.len().min(12)]
        );
        Ok(EngineSource {
            engine,
            about,
            layout: b.layout(),
        })
    }

    /// An engine already built; `about` says what it runs (for the log).
    pub fn new(engine: Engine, about: impl Into<String>) -> EngineSource {
        let layout = engine.layout();
        EngineSource {
            engine,
            about: about.into(),
            layout,
        }
    }

    pub fn engine(&self) -> &Engine {
        &self.engine
    }

    pub fn engine_stats(&self) -> EngineStats {
        self.engine.stats()
    }

    fn decided(d: Decision) -> Decided {
        let detail = serde_json::json!({
            "sttr": [d.sttr.0, d.sttr.1],
            "mlp": [d.mlp.0, d.mlp.1],
            "weights": [d.weights.0, d.weights.1],
            "frames": [d.frames.start, d.frames.end],
            "motion": d.motion,
            "held_back": d.held_back,
            "held_by": d.held_by,
            "hand_motion": d.hand_motion,
            "turn": d.turn,
            "tip": d.tip,
            "index_reach": d.index_reach,
            "highest_tip": d.highest_tip,
        });
        Decided {
            t: d.t,
            gesture: d.gesture,
            confidence: d.confidence,
            fired: d.fired,
            stalled: d.stalled,
            detail: Some(detail),
            votes: Some([d.sttr, d.mlp]),
        }
    }
}

impl DecisionSource for EngineSource {
    fn push(&mut self, frame: &Frame, t: f64) -> Result<Option<Decided>, SessionError> {
        Ok(self.engine.push(frame, t)?.map(Self::decided))
    }

    fn tick(&mut self, t: f64) -> Option<Decided> {
        self.engine.tick(t).map(Self::decided)
    }

    fn describe(&self) -> String {
        self.about.clone()
    }

    fn stats(&self) -> Option<serde_json::Value> {
        serde_json::to_value(self.engine.stats()).ok()
    }

    fn layout(&self) -> Option<Layout> {
        Some(self.layout)
    }

    fn fires(&self) -> bool {
        true
    }

    fn engine_config(&self) -> Option<&Config> {
        Some(self.engine.config())
    }

    fn set_engine_config(&mut self, cfg: Config) -> Result<(), ConfigError> {
        self.engine.set_config(cfg)
    }
}
