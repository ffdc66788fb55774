//! What the mission reports for the run log: its transitions and notable decisions.

use serde::Serialize;

/// One entry of the mission log, drained with [`crate::Mission::drain_log`]; serialises as one JSON
/// object per entry (`{"kind":"transition","t":12.3,"from":"Search","to":"Approach","reason":"..."}`).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum LogEntry {
    /// The machine moved from one state to another.
    Transition {
        t: f64,
        from: &'static str,
        to: &'static str,
        reason: String,
    },
    /// Something worth knowing that changed no state (an ignored gesture, a rejected input).
    Note {
        t: f64,
        state: &'static str,
        message: String,
    },
}

impl LogEntry {
    pub fn t(&self) -> f64 {
        match self {
            LogEntry::Transition { t, .. } | LogEntry::Note { t, .. } => *t,
        }
    }
}
