//! The run's outputs for people: a JSON-lines log and a live status line on a terminal.

use std::fs::File;
use std::io::{BufWriter, IsTerminal, Write};
use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::Context;
use serde_json::{Value, json};

/// Unix time in seconds, to line the log up with the vehicle's own logs.
fn unix_now() -> f64 {
    let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH);
    now.map(|d| (d.as_secs_f64() * 1000.0).round() / 1000.0)
        .unwrap_or(0.0)
}

/// JSON-lines log (one object per line, each with `kind`, `t` the recording time in seconds and `wall`
/// the Unix time) plus the status line.
pub struct Journal {
    file: Option<(BufWriter<File>, String)>,
    status: bool,
    last_status: Option<Instant>,
}

impl Journal {
    pub fn open(log: Option<&Path>) -> anyhow::Result<Journal> {
        let file = match log {
            Some(p) => {
                let f = File::create(p).with_context(|| format!("cannot create log {}", p.display()))?;
                Some((BufWriter::new(f), p.display().to_string()))
            }
            None => None,
        };
        Ok(Journal {
            file,
            status: std::io::stderr().is_terminal(),
            last_status: None,
        })
    }

    /// Append `entry` (an object) with `kind` and `t` set.
    pub fn log(&mut self, kind: &str, t: f64, mut entry: Value) -> anyhow::Result<()> {
        let Some((w, path)) = self.file.as_mut() else {
            return Ok(());
        };
        if !entry.is_object() {
            entry = json!({ "value": entry });
        }
        if let Some(map) = entry.as_object_mut() {
            map.insert("kind".into(), json!(kind));
            map.insert("t".into(), json!((t * 1000.0).round() / 1000.0));
            map.insert("wall".into(), json!(unix_now()));
        }
        serde_json::to_writer(&mut *w, &entry).with_context(|| format!("writing log {path}"))?;
        w.write_all(b"\n")
            .with_context(|| format!("writing log {path}"))?;
        Ok(())
    }

    /// Log an entry that carries its own `kind` and `t` (the mission's log entries); `wall` is added.
    pub fn log_tagged(&mut self, entry: &impl serde::Serialize) -> anyhow::Result<()> {
        let Some((w, path)) = self.file.as_mut() else {
            return Ok(());
        };
        let mut value = serde_json::to_value(entry).with_context(|| format!("writing log {path}"))?;
        if let Some(map) = value.as_object_mut() {
            map.insert("wall".into(), json!(unix_now()));
        }
        serde_json::to_writer(&mut *w, &value).with_context(|| format!("writing log {path}"))?;
        w.write_all(b"\n")
            .with_context(|| format!("writing log {path}"))?;
        Ok(())
    }

    /// Redraw the status line, at most 10 times a second, on a terminal only.
    pub fn status(&mut self, line: impl FnOnce() -> String) {
        if !self.status
            || self
                .last_status
                .is_some_and(|t| t.elapsed() < Duration::from_millis(100))
        {
            return;
        }
        self.last_status = Some(Instant::now());
        let mut err = std::io::stderr().lock();
        let _ = write!(err, "\r\x1b[2K{}", line());
        let _ = err.flush();
    }

    pub fn finish(&mut self) -> anyhow::Result<()> {
        if self.status && self.last_status.is_some() {
            eprintln!();
        }
        if let Some((w, path)) = self.file.as_mut() {
            w.flush().with_context(|| format!("writing log {path}"))?;
        }
        Ok(())
    }
}
