//! Live retuning: `diverlink run` reads its `--config` file again when the file changes (its modification
//! time, looked at before every step) or on SIGUSR1 (SIGHUP stops the run: `stop.rs`). The new config is
//! validated first, checked against the running mission, then applied between two steps as a whole; an
//! invalid edit keeps the running configuration and says why in the log (`config` entries) and on stderr.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::Context;
use diverlink::config::ConfigWatcher;
use diverlink::session::{Session, Vehicle};
use serde_json::json;
use signal_hook::consts::SIGUSR1;

use super::journal::Journal;
use super::settings::Settings;

pub struct Reload {
    settings: Settings,
    watcher: ConfigWatcher,
    asked: Arc<AtomicBool>,
}

impl Reload {
    pub fn watch(path: &Path, settings: Settings) -> anyhow::Result<Reload> {
        let asked = Arc::new(AtomicBool::new(false));
        signal_hook::flag::register(SIGUSR1, asked.clone()).context("installing the SIGUSR1 handler")?;
        Ok(Reload {
            settings,
            watcher: ConfigWatcher::new(path),
            asked,
        })
    }

    /// Before a step at time `t`: when the file changed or SIGUSR1 came, read it again and apply it.
    pub fn poll<V: Vehicle>(
        &mut self,
        t: f64,
        session: &mut Session<V>,
        journal: &mut Journal,
    ) -> anyhow::Result<()> {
        let changed = self.watcher.changed();
        let asked = self.asked.swap(false, Ordering::Relaxed);
        if !(changed || asked) {
            return Ok(());
        }
        let path = self.settings.path.as_deref().map(|p| p.display().to_string()).unwrap_or_default();
        let trigger = if asked { "SIGUSR1" } else { "file changed" };
        let applied = self.settings.reread().and_then(|engine| {
            if session.source().engine_config() == Some(&engine) {
                return Ok(false);
            }
            session
                .set_engine_config(engine.clone())
                .map_err(|e| e.to_string())?;
            self.settings.engine = engine;
            Ok(true)
        });
        match applied {
            Ok(true) => {
                eprintln!("run: config {path} reloaded ({trigger}) at t={t:.2}s");
                journal.log(
                    "config",
                    t,
                    json!({ "path": path, "trigger": trigger, "applied": true }),
                )?;
            }
            Ok(false) => {
                journal.log(
                    "config",
                    t,
                    json!({ "path": path, "trigger": trigger, "applied": false, "unchanged": true }),
                )?;
            }
            Err(e) => {
                eprintln!("run: config {path}: edit not applied, the running configuration stays: {e}");
                journal.log(
                    "config",
                    t,
                    json!({ "path": path, "trigger": trigger, "applied": false, "error": e }),
                )?;
            }
        }
        Ok(())
    }
}
