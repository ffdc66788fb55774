//! Where decisions come from: the arbitration engine, or a decision file replayed in time.

use std::path::Path;

use anyhow::Context;
use diverlink::config::Config;
use diverlink::decision_file::DecisionFile;
use diverlink::engine::{Decision, Engine};
use diverlink::keypoints::Layout;
use diverlink::recognisers::{Bundle, default_bundle_dir};
use diverlink::{Frame, Gesture};
use serde::Serialize;

/// One decision as the run loop uses it and logs it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Decided {
    pub t: f64,
    pub gesture: Gesture,
    pub confidence: f32,
    /// True on the step the engine fires a command (always false from a decision file, whose decider
    /// says it has no policy: [`Decider::fires`]).
    pub fired: bool,
    /// The stream stalled (no usable keypoints): the mission hears `NoDecision`.
    pub stalled: bool,
    /// The recognisers' own votes, for the log (engine only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub detail: Option<serde_json::Value>,
    /// The (ST-TR, MLP) top classes and probabilities, for the annotated video (engine only).
    #[serde(skip)]
    pub votes: Option<[(Gesture, f32); 2]>,
}

pub trait Decider {
    /// A frame at recording time `t` (seconds).
    fn push(&mut self, frame: &Frame, t: f64) -> anyhow::Result<Option<Decided>>;
    /// Time passes with no frame (after the source ends).
    fn tick(&mut self, t: f64) -> Option<Decided>;
    fn describe(&self) -> String;
    /// Counters for the end of the log.
    fn stats(&self) -> Option<serde_json::Value> {
        None
    }
    /// The keypoint layout the decider expects (None: any).
    fn layout(&self) -> Option<Layout> {
        None
    }
    /// True when the decider has a decision policy, so that [`Decided::fired`] is its verdict and the
    /// mission acts on a gesture other than STOP exactly on a fire; false (a decision file) leaves
    /// counting to the mission's own gate (`decisions.*`, docs/mission.md).
    fn fires(&self) -> bool {
        false
    }
}

/// Decisions from a decision file ([`DecisionFile`]), repeated on every frame between one line's `t`
/// and the next, as the engine decides on every frame.
pub struct FileDecider {
    file: DecisionFile,
    path: String,
}

impl FileDecider {
    pub fn open(path: &Path) -> anyhow::Result<FileDecider> {
        Ok(FileDecider {
            file: DecisionFile::read(path)?,
            path: path.display().to_string(),
        })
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

impl Decider for FileDecider {
    fn push(&mut self, _frame: &Frame, t: f64) -> anyhow::Result<Option<Decided>> {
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
pub struct EngineDecider {
    engine: Engine,
    about: String,
    layout: Layout,
}

impl EngineDecider {
    /// The bundle at `bundle` (default `models/default`), with `config` or the bundle's `engine.toml`.
    /// The engine on `bundle` (default: the default bundle) with `cfg` (see [`Config::for_engine`]).
    pub fn open(bundle: Option<&Path>, cfg: Config) -> anyhow::Result<EngineDecider> {
        let dir = bundle.map(Path::to_path_buf).unwrap_or_else(default_bundle_dir);
        let b = Bundle::load(&dir).with_context(|| format!("loading the model bundle {}", dir.display()))?;
        let engine =
            Engine::new(&b, cfg).with_context(|| format!("building the engine for {}", dir.display()))?;
        let hash = b.hash();
        let about = format!(
            "engine on bundle {} ({})",
            dir.display(),
            &hash[..hash.len().min(12)]
        );
        Ok(EngineDecider {
            engine,
            about,
            layout: b.layout(),
        })
    }

    fn decided(d: Decision) -> Decided {
        let detail = serde_json::json!({
            "sttr": [d.sttr.0, d.sttr.1],
            "mlp": [d.mlp.0, d.mlp.1],
            "weights": [d.weights.0, d.weights.1],
            "frames": [d.frames.start, d.frames.end],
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

impl Decider for EngineDecider {
    fn push(&mut self, frame: &Frame, t: f64) -> anyhow::Result<Option<Decided>> {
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
}
