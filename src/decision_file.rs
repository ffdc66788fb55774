//! Decision files: JSON lines of timed gesture decisions that stand in for the engine (`diverlink run
//! --decisions`), to replay a logged or hand-written decision stream through the mission and the link.
//!
//! One line per decision, `{"t": 2.0, "gesture": "OKAY", "confidence": 0.9, "stalled": false}`; `t` is
//! recording time in seconds and never goes back, `confidence` defaults to 1 and `stalled` to false.
//! Each line holds from its `t` until the next line's. The format is in `docs/ardusub.md`.

use std::path::Path;

use serde::Deserialize;

use crate::gesture::Gesture;

/// What a line must look like, for the error messages.
const EXPECTED: &str = r#"{"t": SECONDS, "gesture": NAME, "confidence": 0..1}"#;

/// Why a decision file was refused. `origin` names the file (or whatever the text came from); `line` is
/// 1-based and counts blank lines too, so that it matches an editor's.
#[derive(Debug, thiserror::Error)]
pub enum DecisionFileError {
    #[error("cannot read {origin}: {reason}")]
    Io { origin: String, reason: String },
    #[error("{origin} line {line}: expected {EXPECTED}: {reason}")]
    Syntax {
        origin: String,
        line: usize,
        reason: String,
    },
    #[error("{origin} line {line}: unknown gesture {name:?}; known: {known}", known = Gesture::known_names())]
    UnknownGesture {
        origin: String,
        line: usize,
        name: String,
    },
    #[error("{origin} line {line}: t = {t} must be finite, >= 0 and not before the previous line")]
    Time { origin: String, line: usize, t: f64 },
    #[error("{origin} line {line}: confidence {confidence} must be in [0, 1]")]
    Confidence {
        origin: String,
        line: usize,
        confidence: f32,
    },
    #[error("{origin}: no decisions in the file")]
    Empty { origin: String },
}

/// One line of a decision file, checked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FileDecision {
    /// Recording time (s) from which the decision holds.
    pub t: f64,
    pub gesture: Gesture,
    /// In [0, 1].
    pub confidence: f32,
    /// The stream stalled (no usable keypoints): the mission hears `NoDecision`.
    pub stalled: bool,
}

/// A line as written, before the checks.
#[derive(Deserialize)]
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

/// A parsed decision file: at least one decision, `t` non-decreasing.
#[derive(Debug, Clone, PartialEq)]
pub struct DecisionFile {
    decisions: Vec<FileDecision>,
}

impl DecisionFile {
    /// Read and check the file at `path`; errors name it.
    pub fn read(path: &Path) -> Result<DecisionFile, DecisionFileError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| DecisionFileError::Io {
            origin: origin.clone(),
            reason: e.to_string(),
        })?;
        Self::parse(&text, &origin)
    }

    /// Parse and check the text of a decision file; errors name `origin` and the line. Blank lines are
    /// skipped.
    pub fn parse(text: &str, origin: &str) -> Result<DecisionFile, DecisionFileError> {
        let mut decisions: Vec<FileDecision> = Vec::new();
        for (i, raw) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
            let line = i + 1;
            let origin = || origin.to_string();
            let l: Line = serde_json::from_str(raw).map_err(|e| DecisionFileError::Syntax {
                origin: origin(),
                line,
                reason: e.to_string(),
            })?;
            let gesture =
                Gesture::parse_name(&l.gesture).ok_or_else(|| DecisionFileError::UnknownGesture {
                    origin: origin(),
                    line,
                    name: l.gesture.clone(),
                })?;
            if !l.t.is_finite() || l.t < 0.0 || decisions.last().is_some_and(|p| l.t < p.t) {
                return Err(DecisionFileError::Time {
                    origin: origin(),
                    line,
                    t: l.t,
                });
            }
            if !(0.0..=1.0).contains(&l.confidence) {
                return Err(DecisionFileError::Confidence {
                    origin: origin(),
                    line,
                    confidence: l.confidence,
                });
            }
            decisions.push(FileDecision {
                t: l.t,
                gesture,
                confidence: l.confidence,
                stalled: l.stalled,
            });
        }
        if decisions.is_empty() {
            return Err(DecisionFileError::Empty {
                origin: origin.to_string(),
            });
        }
        Ok(DecisionFile { decisions })
    }

    /// Every decision, in file order (never empty).
    pub fn decisions(&self) -> &[FileDecision] {
        &self.decisions
    }

    /// The decision holding at recording time `t`: the last line whose `t` is at or before it. `None`
    /// before the first line (and for a NaN `t`).
    pub fn at(&self, t: f64) -> Option<&FileDecision> {
        let i = self.decisions.partition_point(|d| d.t <= t);
        self.decisions.get(i.checked_sub(1)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<DecisionFile, DecisionFileError> {
        DecisionFile::parse(text, "d.jsonl")
    }

    #[test]
    fn lines_hold_until_the_next_one() {
        let f = parse(
            "{\"t\": 0.0, \"gesture\": \"NONE\", \"confidence\": 0.9}\n\n\
             {\"t\": 2.0, \"gesture\": \"ascend\"}\n\
             {\"t\": 2.0, \"gesture\": \"OK\", \"stalled\": true}\n",
        )
        .unwrap();
        assert_eq!(f.decisions().len(), 3);
        assert_eq!(
            f.decisions()[1],
            FileDecision {
                t: 2.0,
                gesture: Gesture::Ascend,
                confidence: 1.0,
                stalled: false
            }
        );
        assert_eq!(f.at(-0.1), None);
        assert_eq!(f.at(f64::NAN), None);
        assert_eq!(f.at(0.0).map(|d| d.gesture), Some(Gesture::None));
        assert_eq!(f.at(1.99).map(|d| d.confidence), Some(0.9));
        // Two lines at the same time: the later one holds.
        assert_eq!(
            f.at(2.0).map(|d| (d.gesture, d.stalled)),
            Some((Gesture::Okay, true))
        );
        assert_eq!(f.at(1e9).map(|d| d.gesture), Some(Gesture::Okay));
    }

    #[test]
    fn defects_name_the_file_the_line_and_what_was_expected() {
        let err = |text: &str| parse(text).unwrap_err();
        let e = err("\n{\"t\": 0.0, \"gesture\": \"WAVE\"}");
        assert!(
            matches!(e, DecisionFileError::UnknownGesture { line: 2, .. }),
            "{e:?}"
        );
        let msg = e.to_string();
        assert!(
            msg.starts_with("d.jsonl line 2: ") && msg.contains("WAVE") && msg.contains("BUDDY_UP"),
            "{msg}"
        );

        let e = err("{\"t\": 0.0, \"gesture\": \"STOP\", \"speed\": 1}");
        assert!(matches!(e, DecisionFileError::Syntax { line: 1, .. }), "{e:?}");
        assert!(
            e.to_string().contains("speed") && e.to_string().contains("SECONDS"),
            "{e}"
        );
        assert!(matches!(err("not json"), DecisionFileError::Syntax { .. }));
        assert!(matches!(
            err("{\"gesture\": \"STOP\"}"),
            DecisionFileError::Syntax { .. }
        ));

        let e = err("{\"t\": 1.0, \"gesture\": \"STOP\"}\n{\"t\": 0.5, \"gesture\": \"STOP\"}");
        assert!(
            matches!(e, DecisionFileError::Time { line: 2, t: 0.5, .. }),
            "{e:?}"
        );
        assert!(matches!(
            err("{\"t\": -1, \"gesture\": \"STOP\"}"),
            DecisionFileError::Time { .. }
        ));

        let e = err("{\"t\": 0, \"gesture\": \"STOP\", \"confidence\": 1.5}");
        assert!(matches!(e, DecisionFileError::Confidence { .. }), "{e:?}");
        assert!(e.to_string().contains("[0, 1]"), "{e}");

        assert!(matches!(err(""), DecisionFileError::Empty { .. }));
        assert!(matches!(err("  \n\n"), DecisionFileError::Empty { .. }));
    }

    #[test]
    fn a_missing_file_is_named() {
        let e = DecisionFile::read(Path::new("no/such/decisions.jsonl")).unwrap_err();
        assert!(matches!(e, DecisionFileError::Io { .. }), "{e:?}");
        assert!(e.to_string().contains("no/such/decisions.jsonl"), "{e}");
    }
}
