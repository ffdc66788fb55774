//! The library's progress as bars on stderr, when stderr is a terminal (quiet in CI and in pipes).

use std::io::IsTerminal;
use std::sync::Arc;

use diverlink::progress::{Progress, Sink, Task};
use indicatif::{ProgressBar, ProgressStyle};

/// Bars when `show` and stderr is a terminal, silence otherwise.
pub fn bars(show: bool) -> Progress {
    if show && std::io::stderr().is_terminal() {
        Progress::new(Arc::new(Bars))
    } else {
        Progress::silent()
    }
}

struct Bars;

impl Sink for Bars {
    fn start(&self, what: &str, len: u64) -> Box<dyn Task> {
        let bar = ProgressBar::new(len);
        if let Ok(style) =
            ProgressStyle::with_template("{prefix:>12} [{bar:30}] {pos}/{len} {msg} ({elapsed})")
        {
            bar.set_style(style.progress_chars("=> "));
        }
        bar.set_prefix(what.to_string());
        Box::new(Bar(bar))
    }
}

struct Bar(ProgressBar);

impl Task for Bar {
    fn advance(&self, n: u64) {
        self.0.inc(n);
    }

    fn message(&self, msg: &str) {
        self.0.set_message(msg.to_string());
    }
}

impl Drop for Bar {
    fn drop(&mut self) {
        self.0.finish_and_clear();
    }
}
