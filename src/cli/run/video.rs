//! Live keypoints for `diverlink run` (feature `video`): frames from a video file, camera, image folder,
//! RTP stream or GStreamer pipeline through the MediaPipe extractor, and the annotated video out (a file,
//! an RTP stream, or both).

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context;
use diverlink::keypoints::Layout;
use diverlink::session::Decided;
use diverlink::vision::capture::Next as Captured;
use diverlink::vision::{
    self, AnnotatedWriter, Annotation, Capture, Extractor, FrameSource, Latency, Mode, PipelineOptions,
    RtpWriter, SourceSpec, StreamTarget,
};
use opencv::core::Mat;

use super::feed::Next;
use super::stop::Stop;
use opencv::prelude::*;

/// How often the wait for a live source to open looks at the stop flag.
const STOP_POLL: Duration = Duration::from_millis(50);

/// Frames read and turned into keypoints one at a time, as they arrive.
pub struct VideoFeed {
    input: Input,
    extractor: Extractor,
    bgr: Mat,
    annotate: Option<PathBuf>,
    writer: Option<AnnotatedWriter>,
    /// `--stream-out` and its sender, opened on the first frame (boxed: the feed is moved about).
    stream: Option<Box<(StreamTarget, Option<RtpWriter>)>>,
    timing: Box<Timing>,
}

/// The capture time of the live frame being decided on, and the capture-to-decision latencies.
#[derive(Default)]
struct Timing {
    captured_at: Option<f64>,
    latency: Latency,
}

enum Input {
    /// A video file or image folder, read on the run loop's thread, timed by frame index.
    Recorded(FrameSource),
    /// A camera or pipeline, captured on its own thread and stamped on the wall clock since `epoch`.
    Live { capture: Capture, epoch: Instant },
}

impl VideoFeed {
    /// Open `spec` and an extractor whose layout matches the engine's (`layout`). None when a signal
    /// came while a live source was still opening.
    pub fn open(
        spec: &str,
        layout: Layout,
        models: Option<&Path>,
        annotate: Option<&Path>,
        stream_out: Option<&str>,
        stop: &Stop,
    ) -> anyhow::Result<Option<VideoFeed>> {
        let spec = SourceSpec::parse(spec).context("--source")?;
        let stream_out = stream_out
            .map(StreamTarget::parse)
            .transpose()
            .context("--stream-out")?;
        let mode = match layout {
            Layout::Holistic => Mode::Holistic,
            Layout::Hands => Mode::Hands,
        };
        let opts = PipelineOptions {
            model_dir: models
                .map(Path::to_path_buf)
                .unwrap_or_else(vision::default_model_dir),
            static_image_mode: spec.is_static(),
            ..PipelineOptions::default()
        };
        let mut input = if spec.is_live() {
            let epoch = Instant::now();
            let capture = Capture::start(spec, epoch).context("--source")?;
            Input::Live { capture, epoch }
        } else {
            Input::Recorded(FrameSource::open(spec).context("--source")?)
        };
        // A live source opens on its thread while the models load.
        let extractor = Extractor::new(mode, opts).context("loading the keypoint extractor")?;
        if let Input::Live { capture, .. } = &mut input {
            let mut said = false;
            while !capture.wait_open(STOP_POLL).context("--source")? {
                if stop.requested() {
                    return Ok(None);
                }
                if !said {
                    eprintln!("run: waiting for {} to open ...", capture.spec());
                    said = true;
                }
            }
        }
        Ok(Some(VideoFeed {
            input,
            extractor,
            bgr: Mat::default(),
            annotate: annotate.map(Path::to_path_buf),
            writer: None,
            stream: stream_out.map(|t| Box::new((t, None))),
            timing: Box::default(),
        }))
    }

    pub fn fps(&self) -> f64 {
        match &self.input {
            Input::Recorded(s) => s.fps(),
            Input::Live { capture, .. } => capture.fps(),
        }
    }

    pub fn describe(&self) -> String {
        match &self.input {
            Input::Recorded(s) => s.spec().to_string(),
            Input::Live { capture, .. } => capture.spec().to_string(),
        }
    }

    pub fn frame_count(&self) -> Option<u64> {
        match &self.input {
            Input::Recorded(s) => s.frame_count(),
            Input::Live { capture, .. } => capture.frame_count(),
        }
    }

    /// The clock a live source's frames are stamped on; None for recordings.
    pub fn epoch(&self) -> Option<Instant> {
        match &self.input {
            Input::Recorded(_) => None,
            Input::Live { epoch, .. } => Some(*epoch),
        }
    }

    /// The capture's counters and the capture-to-decision latency (live sources), for the log's `end`.
    pub fn capture_stats(&self) -> Option<serde_json::Value> {
        match &self.input {
            Input::Recorded(_) => None,
            Input::Live { capture, .. } => {
                let mut v = serde_json::to_value(capture.stats()).ok()?;
                v["latency"] = serde_json::to_value(self.timing.latency.summary()).ok()?;
                Some(v)
            }
        }
    }

    /// The same for the pilot, one line.
    pub fn capture_summary(&self) -> Option<String> {
        let Input::Live { capture, .. } = &self.input else {
            return None;
        };
        let s = capture.stats();
        let latency = self
            .timing
            .latency
            .summary()
            .map_or("no frame decided".into(), |l| {
                format!(
                    "capture to decision p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms",
                    l.p50_ms, l.p99_ms, l.max_ms
                )
            });
        Some(format!(
            "{} frames captured, {} decided, {} dropped (the newest frame wins); {latency}",
            s.captured, s.taken, s.dropped
        ))
    }

    /// The next frame's time and keypoints; from a live source, waiting at most `wait` for it.
    pub fn next(&mut self, wait: Duration) -> anyhow::Result<Next> {
        let t = match &mut self.input {
            Input::Recorded(source) => {
                match source
                    .read(&mut self.bgr)
                    .context("reading the next video frame")?
                {
                    Some(t) => t,
                    None => return Ok(Next::End),
                }
            }
            Input::Live { capture, epoch } => {
                match capture.next(wait).context("reading the next video frame")? {
                    Captured::Frame(f) => {
                        self.bgr = f.image;
                        self.timing.captured_at = Some(f.t);
                        f.t
                    }
                    Captured::Timeout => return Ok(Next::Idle(epoch.elapsed().as_secs_f64())),
                    Captured::End => return Ok(Next::End),
                }
            }
        };
        let ex = self
            .extractor
            .process(&self.bgr, t)
            .with_context(|| format!("extracting keypoints at t = {t:.3} s"))?;
        Ok(Next::Frame(t, ex.frame))
    }

    /// After the run's step on the last frame read: its capture-to-decision latency (live sources), then
    /// the frame drawn with its keypoints, the latest decision and votes, the mission state and the
    /// command, into `--annotate` and `--stream-out`.
    pub fn annotate(
        &mut self,
        frame: &diverlink::Frame,
        decided: Option<&Decided>,
        state: &str,
        status: &str,
    ) -> anyhow::Result<()> {
        if let (Some(t), Input::Live { epoch, .. }) = (self.timing.captured_at.take(), &self.input) {
            self.timing.latency.record(epoch.elapsed().as_secs_f64() - t);
        }
        if self.annotate.is_none() && self.stream.is_none() {
            return Ok(());
        }
        let labels: Vec<(String, f32)> = decided
            .and_then(|d| d.votes)
            .map(|[sttr, mlp]| {
                vec![
                    (format!("ST-TR {}", sttr.0), sttr.1),
                    (format!("MLP {}", mlp.0), mlp.1),
                ]
            })
            .unwrap_or_default();
        let probabilities: Vec<(&str, f32)> = labels.iter().map(|(l, p)| (l.as_str(), *p)).collect();
        let gesture = decided.map(|d| {
            let name = if d.stalled {
                "stalled".to_string()
            } else {
                d.gesture.to_string()
            };
            (name, d.confidence)
        });
        let a = Annotation {
            frame: Some(frame),
            probabilities: &probabilities,
            decision: gesture.as_ref().map(|(g, c)| (g.as_str(), *c)),
            mission_state: Some(state),
            status: Some(status),
        };
        self.draw(&a)
    }

    fn draw(&mut self, a: &Annotation) -> anyhow::Result<()> {
        let (w, h) = (self.bgr.cols(), self.bgr.rows());
        if let (Some(path), None) = (&self.annotate, &self.writer) {
            let writer = AnnotatedWriter::create(path, self.fps(), w, h)
                .with_context(|| format!("--annotate {}", path.display()))?;
            self.writer = Some(writer);
        }
        let fps = self.fps();
        if let Some((target, writer @ None)) = self.stream.as_deref_mut() {
            *writer = Some(RtpWriter::create(target, fps, w, h).context("--stream-out")?);
        }
        vision::draw_annotation(&mut self.bgr, a).context("drawing the annotation")?;
        if let (Some(w), Some(path)) = (self.writer.as_mut(), &self.annotate) {
            w.write(&self.bgr)
                .with_context(|| format!("writing {}", path.display()))?;
        }
        if let Some((_, Some(rtp))) = self.stream.as_deref_mut() {
            rtp.write(&self.bgr)
                .with_context(|| format!("streaming to {}", rtp.target()))?;
        }
        Ok(())
    }

    /// Close the annotated video and stream; returns the frames written to the video.
    pub fn finish(self) -> anyhow::Result<Option<u64>> {
        if let Some((_, Some(rtp))) = self.stream.map(|b| *b) {
            let target = rtp.target().to_string();
            let n = rtp.finish().context("closing the RTP stream")?;
            eprintln!("run: streamed {n} annotated frames to {target}");
        }
        match self.writer {
            Some(w) => Ok(Some(w.finish().context("closing the annotated video")?)),
            None => Ok(None),
        }
    }
}
