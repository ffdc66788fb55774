//! Progress of long work (training epochs, evaluation clips and streams, video extraction), reported to
//! whoever runs it. The library draws nothing: `diverlink`'s command line draws bars on a terminal, an
//! embedding program logs the steps or passes [`Progress::silent`].

use std::fmt;
use std::sync::Arc;

/// Receives the progress of the tasks a long call runs, one after another or side by side.
pub trait Sink: Send + Sync {
    /// A task of `len` steps starts; `what` names it ("clips", "streams", "sttr", a test set's name).
    fn start(&self, what: &str, len: u64) -> Box<dyn Task>;
}

/// One running task. Dropping it ends the task.
pub trait Task: Send + Sync {
    /// `n` more steps are done (called from worker threads too).
    fn advance(&self, n: u64);
    /// A short status line for the task (for example the last epoch's losses).
    fn message(&self, _msg: &str) {}
}

/// Where a call reports its progress: nowhere (the default) or a [`Sink`].
#[derive(Clone, Default)]
pub struct Progress(Option<Arc<dyn Sink>>);

impl Progress {
    pub fn new(sink: Arc<dyn Sink>) -> Progress {
        Progress(Some(sink))
    }

    pub fn silent() -> Progress {
        Progress(None)
    }

    pub fn is_silent(&self) -> bool {
        self.0.is_none()
    }

    /// Start a task; with no sink, a task that ignores everything.
    pub fn start(&self, what: &str, len: u64) -> Box<dyn Task> {
        match &self.0 {
            Some(sink) => sink.start(what, len),
            None => Box::new(Ignored),
        }
    }
}

impl fmt::Debug for Progress {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(if self.is_silent() {
            "Progress(silent)"
        } else {
            "Progress(sink)"
        })
    }
}

/// Options that differ only in where their progress goes are the same options.
impl PartialEq for Progress {
    fn eq(&self, _: &Progress) -> bool {
        true
    }
}

struct Ignored;

impl Task for Ignored {
    fn advance(&self, _: u64) {}
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;

    #[derive(Default)]
    struct Log(Arc<Mutex<Vec<String>>>);

    struct LogTask(Arc<Mutex<Vec<String>>>, String);

    impl Sink for Log {
        fn start(&self, what: &str, len: u64) -> Box<dyn Task> {
            self.0.lock().unwrap().push(format!("start {what} {len}"));
            Box::new(LogTask(self.0.clone(), what.to_string()))
        }
    }

    impl Task for LogTask {
        fn advance(&self, n: u64) {
            self.0.lock().unwrap().push(format!("{} +{n}", self.1));
        }
    }

    impl Drop for LogTask {
        fn drop(&mut self) {
            self.0.lock().unwrap().push(format!("end {}", self.1));
        }
    }

    #[test]
    fn a_sink_sees_every_task_from_start_to_end_and_silence_sees_nothing() {
        let log = Log::default();
        let lines = log.0.clone();
        let p = Progress::new(Arc::new(log));
        {
            let t = p.start("clips", 2);
            t.advance(1);
            t.advance(1);
        }
        assert_eq!(
            *lines.lock().unwrap(),
            ["start clips 2", "clips +1", "clips +1", "end clips"]
        );
        let quiet = Progress::silent();
        quiet.start("clips", 2).advance(1);
        assert!(quiet.is_silent() && !p.is_silent());
        assert_eq!(format!("{quiet:?}"), "Progress(silent)");
    }
}
