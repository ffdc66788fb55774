//! The run's outputs for people: a JSON-lines log and a live status line on a terminal.
//!
//! The log must survive the run being killed, crashing or losing power. Each line reaches the kernel as
//! one `write` of the whole line and its newline (no user-space buffer holds lines back), so a kill or a
//! crash loses nothing and at worst leaves the last line cut short. A thread beside the run loop flushes
//! what was written to the disk (`fdatasync`) as soon as there is something new, so that the control loop
//! never waits for the disk; a power cut loses at most the lines written while the last flush was under
//! way (one flush takes a millisecond or so on a local disk, more on an SD card).

use std::fs::File;
use std::io::{IsTerminal, Write};
use std::path::Path;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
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
    file: Option<LogFile>,
    status: bool,
    last_status: Option<Instant>,
}

struct LogFile {
    file: Arc<File>,
    path: String,
    line: Vec<u8>,
    flusher: Arc<Flusher>,
    syncer: Option<JoinHandle<()>>,
}

/// What the run loop tells the flushing thread.
#[derive(Default)]
struct SyncState {
    /// Lines were written since the last flush began.
    dirty: bool,
    closed: bool,
    error: Option<std::io::Error>,
}

#[derive(Default)]
struct Flusher {
    state: Mutex<SyncState>,
    wake: Condvar,
}

impl Flusher {
    fn lock(&self) -> MutexGuard<'_, SyncState> {
        self.state.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
    }
}

fn flush_loop(file: &File, sync: &Flusher) {
    let mut st = sync.lock();
    loop {
        while !st.dirty && !st.closed {
            st = sync
                .wake
                .wait(st)
                .unwrap_or_else(|poisoned| poisoned.into_inner());
        }
        if !st.dirty {
            return;
        }
        st.dirty = false;
        drop(st);
        let result = file.sync_data();
        st = sync.lock();
        if let Err(e) = result {
            st.error.get_or_insert(e);
        }
    }
}

impl LogFile {
    fn create(p: &Path) -> anyhow::Result<LogFile> {
        let path = p.display().to_string();
        let file = Arc::new(File::create(p).with_context(|| format!("cannot create log {path}"))?);
        let flusher = Arc::new(Flusher::default());
        let syncer = {
            let (file, flusher) = (file.clone(), flusher.clone());
            std::thread::Builder::new()
                .name("log-sync".into())
                .spawn(move || flush_loop(&file, &flusher))
                .with_context(|| format!("log {path}: cannot start the thread that flushes it"))?
        };
        Ok(LogFile {
            file,
            path,
            line: Vec::with_capacity(512),
            flusher,
            syncer: Some(syncer),
        })
    }

    fn append(&mut self, entry: &Value) -> anyhow::Result<()> {
        self.line.clear();
        serde_json::to_writer(&mut self.line, entry).with_context(|| format!("writing log {}", self.path))?;
        self.line.push(b'\n');
        (&*self.file)
            .write_all(&self.line)
            .with_context(|| format!("writing log {}", self.path))?;
        let mut st = self.flusher.lock();
        st.dirty = true;
        if let Some(e) = st.error.take() {
            return Err(e).with_context(|| format!("flushing log {} to disk", self.path));
        }
        drop(st);
        self.flusher.wake.notify_one();
        Ok(())
    }

    /// Stop the flushing thread and flush what is left.
    fn close(&mut self) -> anyhow::Result<()> {
        let Some(syncer) = self.syncer.take() else {
            return Ok(());
        };
        self.flusher.lock().closed = true;
        self.flusher.wake.notify_one();
        let _ = syncer.join();
        if let Some(e) = self.flusher.lock().error.take() {
            return Err(e).with_context(|| format!("flushing log {} to disk", self.path));
        }
        self.file
            .sync_data()
            .with_context(|| format!("flushing log {} to disk", self.path))
    }
}

impl Drop for LogFile {
    fn drop(&mut self) {
        let _ = self.close();
    }
}

impl Journal {
    pub fn open(log: Option<&Path>) -> anyhow::Result<Journal> {
        Ok(Journal {
            file: log.map(LogFile::create).transpose()?,
            status: std::io::stderr().is_terminal(),
            last_status: None,
        })
    }

    /// Append `entry` (an object) with `kind` and `t` set.
    pub fn log(&mut self, kind: &str, t: f64, mut entry: Value) -> anyhow::Result<()> {
        let Some(file) = self.file.as_mut() else {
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
        file.append(&entry)
    }

    /// Log an entry that carries its own `kind` and `t` (the mission's log entries); `wall` is added.
    pub fn log_tagged(&mut self, entry: &impl serde::Serialize) -> anyhow::Result<()> {
        let Some(file) = self.file.as_mut() else {
            return Ok(());
        };
        let mut value = serde_json::to_value(entry).with_context(|| format!("writing log {}", file.path))?;
        if let Some(map) = value.as_object_mut() {
            map.insert("wall".into(), json!(unix_now()));
        }
        file.append(&value)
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
        match self.file.as_mut() {
            Some(f) => f.close(),
            None => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_line_is_in_the_file_as_soon_as_it_is_logged() {
        let dir = tempfile::tempdir().expect("tmp");
        let path = dir.path().join("run.jsonl");
        let mut j = Journal::open(Some(&path)).expect("open");
        for i in 0..3 {
            j.log("command", f64::from(i), json!({ "i": i })).expect("log");
            // Read back through another handle, before finish(): nothing waits in a buffer.
            let text = std::fs::read_to_string(&path).expect("read");
            let lines: Vec<Value> = text
                .lines()
                .map(|l| serde_json::from_str(l).expect("a whole JSON line"))
                .collect();
            assert_eq!(lines.len(), i as usize + 1, "{text}");
            assert!(text.ends_with('\n'));
            assert_eq!(lines[i as usize]["kind"], "command");
        }
        j.finish().expect("finish");
    }
}
