//! Where decisions come from: the arbitration engine, or a decision file replayed in time.

use std::path::Path;

use anyhow::{Context, bail};
use diverlink::config::Config;
use diverlink::engine::{Decision, Engine};
use diverlink::keypoints::Layout;
use diverlink::recognisers::{Bundle, default_bundle_dir};
use diverlink::{Frame, Gesture};
use serde::{Deserialize, Serialize};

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

/// A line of a decision file: `{"t": 2.0, "gesture": "OKAY", "confidence": 0.9}` (`confidence` defaults
/// to 1, `stalled` to false).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Line {
    t: f64,
    gesture: String,
    #[serde(default = "one")]
    confidence: f32,
    #[serde(default)]
    stalled: bool,
}

fn one() -> f32 {
    1.0
}

/// Decisions from a JSON-lines file. Each line holds from its `t` until the next line's: it is repeated
/// on every frame in between, as the engine decides on every frame.
pub struct FileDecider {
    lines: Vec<Decided>,
    path: String,
}

impl FileDecider {
    pub fn open(path: &Path) -> anyhow::Result<FileDecider> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
        let mut lines: Vec<Decided> = Vec::new();
        for (i, raw) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
            let at = || format!("{} line {}", path.display(), i + 1);
            let l: Line = serde_json::from_str(raw).with_context(|| {
                format!(
                    "{}: expected {{\"t\": SECONDS, \"gesture\": NAME, \"confidence\": 0..1}}",
                    at()
                )
            })?;
            let gesture = Gesture::parse_name(&l.gesture).with_context(|| {
                format!(
                    "{}: unknown gesture {:?}; known: {}",
                    at(),
                    l.gesture,
                    Gesture::known_names()
                )
            })?;
            if !l.t.is_finite() || l.t < 0.0 || lines.last().is_some_and(|p| l.t < p.t) {
                bail!(
                    "{}: t = {} must be finite, >= 0 and not before the previous line",
                    at(),
                    l.t
                );
            }
            if !(0.0..=1.0).contains(&l.confidence) {
                bail!("{}: confidence {} must be in [0, 1]", at(), l.confidence);
            }
            lines.push(Decided {
                t: l.t,
                gesture,
                confidence: l.confidence,
                fired: false,
                stalled: l.stalled,
                detail: None,
                votes: None,
            });
        }
        if lines.is_empty() {
            bail!("{}: no decisions in the file", path.display());
        }
        Ok(FileDecider {
            lines,
            path: path.display().to_string(),
        })
    }

    fn at(&self, t: f64) -> Option<Decided> {
        let i = self.lines.partition_point(|d| d.t <= t);
        let d = self.lines.get(i.checked_sub(1)?)?;
        Some(Decided { t, ..d.clone() })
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
    pub fn open(bundle: Option<&Path>, config: Option<&Path>) -> anyhow::Result<EngineDecider> {
        let dir = bundle.map(Path::to_path_buf).unwrap_or_else(default_bundle_dir);
        let b = Bundle::load(&dir).with_context(|| format!("loading the model bundle {}", dir.display()))?;
        let cfg = match config {
            Some(p) => Config::from_file(p)?,
            None => Config::for_bundle_dir(&dir)?,
        };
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
