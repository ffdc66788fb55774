//! Live capture: a camera or GStreamer pipeline read on its own thread.
//!
//! A live source cannot be paused while the engine works, and it need not keep its nominal rate. So each
//! frame is stamped the moment it is grabbed (seconds on a monotonic clock from the caller's epoch), only
//! the newest frame waits for the reader (an older one still waiting is dropped and counted), and a
//! reader that asks for a frame gets "none yet" after its timeout, so it can keep time and notice a
//! camera that has stalled instead of blocking with it.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use opencv::core::Mat;
use serde::Serialize;

use super::{FrameSource, SourceSpec, VisionError};

/// One captured frame.
pub struct Captured {
    /// Seconds from the capture's epoch to the moment the frame was grabbed.
    pub t: f64,
    /// The BGR image.
    pub image: Mat,
}

/// What [`Capture::next`] found.
pub enum Next {
    Frame(Captured),
    /// No new frame within the timeout.
    Timeout,
    /// The source ended (end of stream); every later call says so too.
    End,
}

/// Counters of a capture.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct CaptureStats {
    /// Frames grabbed from the source.
    pub captured: u64,
    /// Frames replaced by a newer one before the reader took them.
    pub dropped: u64,
    /// Frames handed to the reader.
    pub taken: u64,
}

/// What the source said when it opened.
#[derive(Debug, Clone, Copy)]
struct Opened {
    fps: f64,
    frame_count: Option<u64>,
}

#[derive(Default)]
struct Slot {
    opened: Option<Opened>,
    newest: Option<Captured>,
    ended: bool,
    error: Option<VisionError>,
    stats: CaptureStats,
}

struct Shared {
    slot: Mutex<Slot>,
    changed: Condvar,
    stop: AtomicBool,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, Slot> {
        self.slot.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    fn wait<'a>(&'a self, guard: MutexGuard<'a, Slot>, d: Duration) -> MutexGuard<'a, Slot> {
        match self.changed.wait_timeout(guard, d) {
            Ok((g, _)) => g,
            Err(poisoned) => poisoned.into_inner().0,
        }
    }
}

/// A source opened and read on its own thread.
pub struct Capture {
    spec: SourceSpec,
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
    opened: Option<Opened>,
}

impl Capture {
    /// Start a thread that opens `spec` and reads it, stamping frames in seconds since `epoch`. Returns
    /// at once; see [`Capture::wait_open`].
    pub fn start(spec: SourceSpec, epoch: Instant) -> Result<Capture, VisionError> {
        let shared = Arc::new(Shared {
            slot: Mutex::new(Slot::default()),
            changed: Condvar::new(),
            stop: AtomicBool::new(false),
        });
        let thread = {
            let (opening, shared) = (spec.clone(), shared.clone());
            std::thread::Builder::new()
                .name("capture".into())
                .spawn(move || capture_loop(opening, epoch, &shared))
                .map_err(|e| VisionError::Open {
                    what: spec.to_string(),
                    reason: format!("cannot start the capture thread: {e}"),
                })?
        };
        Ok(Capture {
            spec,
            shared,
            thread: Some(thread),
            opened: None,
        })
    }

    /// Wait up to `timeout` for the source to open: true once open, false while it is still opening
    /// (a pipeline waits for its first frame), the open error if it failed.
    pub fn wait_open(&mut self, timeout: Duration) -> Result<bool, VisionError> {
        if self.opened.is_some() {
            return Ok(true);
        }
        let deadline = Instant::now() + timeout;
        let mut slot = self.shared.lock();
        loop {
            if let Some(o) = slot.opened {
                self.opened = Some(o);
                return Ok(true);
            }
            if let Some(e) = slot.error.take() {
                return Err(e);
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(false);
            }
            slot = self.shared.wait(slot, left);
        }
    }

    /// The newest frame not yet taken, waiting up to `timeout` for one; a read error ends the capture.
    pub fn next(&mut self, timeout: Duration) -> Result<Next, VisionError> {
        let deadline = Instant::now() + timeout;
        let mut slot = self.shared.lock();
        loop {
            if let Some(f) = slot.newest.take() {
                slot.stats.taken += 1;
                return Ok(Next::Frame(f));
            }
            if let Some(e) = slot.error.take() {
                slot.ended = true;
                return Err(e);
            }
            if slot.ended {
                return Ok(Next::End);
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(Next::Timeout);
            }
            slot = self.shared.wait(slot, left);
        }
    }

    pub fn spec(&self) -> &SourceSpec {
        &self.spec
    }

    /// The source's nominal frame rate (30 when it does not say); 30 before it has opened.
    pub fn fps(&self) -> f64 {
        self.opened.map_or(30.0, |o| o.fps)
    }

    pub fn frame_count(&self) -> Option<u64> {
        self.opened.and_then(|o| o.frame_count)
    }

    pub fn stats(&self) -> CaptureStats {
        self.shared.lock().stats
    }
}

impl Drop for Capture {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
        // A read blocked inside OpenCV (a silent camera) cannot be interrupted: such a thread is left to
        // end with the process rather than hold up the caller.
        if let Some(t) = self.thread.take()
            && t.is_finished()
        {
            let _ = t.join();
        }
    }
}

fn capture_loop(spec: SourceSpec, epoch: Instant, shared: &Shared) {
    let mut source = match FrameSource::open(spec) {
        Ok(s) => s,
        Err(e) => {
            shared.lock().error = Some(e);
            shared.changed.notify_all();
            return;
        }
    };
    shared.lock().opened = Some(Opened {
        fps: source.fps(),
        frame_count: source.frame_count(),
    });
    shared.changed.notify_all();
    while !shared.stop.load(Ordering::SeqCst) {
        let mut image = Mat::default();
        let read = source.read_stamped(&mut image, || epoch.elapsed().as_secs_f64());
        let mut slot = shared.lock();
        match read {
            Ok(Some(t)) => {
                slot.stats.captured += 1;
                if slot.newest.replace(Captured { t, image }).is_some() {
                    slot.stats.dropped += 1;
                }
            }
            Ok(None) => slot.ended = true,
            Err(e) => slot.error = Some(e),
        }
        let done = slot.ended || slot.error.is_some();
        drop(slot);
        shared.changed.notify_all();
        if done {
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use opencv::prelude::*;

    use super::*;
    use crate::vision::source::has_gstreamer;

    /// 30 generated frames as fast as GStreamer makes them, read by a reader slower than that.
    #[test]
    fn a_slow_reader_gets_the_newest_frame_and_the_rest_are_counted_as_dropped() {
        assert!(has_gstreamer(), "this test needs an OpenCV built with GStreamer");
        let spec = SourceSpec::parse(
            "gst:videotestsrc num-buffers=30 ! video/x-raw,width=64,height=48,framerate=300/1 ! \
             videoconvert ! appsink sync=false",
        )
        .expect("a pipeline");
        let epoch = Instant::now();
        let mut cap = Capture::start(spec, epoch).expect("start");
        assert!(cap.wait_open(Duration::from_secs(20)).expect("opens"));
        let mut times = Vec::new();
        loop {
            std::thread::sleep(Duration::from_millis(30));
            match cap.next(Duration::from_secs(5)).expect("read") {
                Next::Frame(f) => {
                    assert_eq!((f.image.cols(), f.image.rows()), (64, 48));
                    times.push(f.t);
                }
                Next::Timeout => panic!("no frame within 5 s"),
                Next::End => break,
            }
        }
        let s = cap.stats();
        assert_eq!(s.captured, 30, "{s:?}");
        assert_eq!(s.taken, times.len() as u64, "{s:?}");
        assert_eq!(s.taken + s.dropped, s.captured, "{s:?}");
        assert!(
            s.dropped > 0,
            "a reader at 33 Hz behind a 300 fps source drops frames: {s:?}"
        );
        assert!(times.windows(2).all(|w| w[0] < w[1]), "{times:?}");
        assert!(times[0] >= 0.0 && *times.last().unwrap() <= epoch.elapsed().as_secs_f64());
        assert!(matches!(cap.next(Duration::ZERO), Ok(Next::End)));
    }

    #[test]
    fn an_open_error_reaches_the_reader() {
        let mut cap =
            Capture::start(SourceSpec::File("/nonexistent/x.mp4".into()), Instant::now()).expect("start");
        let err = cap.wait_open(Duration::from_secs(5)).expect_err("an error");
        assert!(err.to_string().contains("no such file"), "{err}");
    }
}
