//! Live keypoints for `diverlink run` (feature `video`): frames from a video file, camera, image folder
//! or GStreamer pipeline through the MediaPipe extractor, and the annotated video out.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context;
use diverlink::keypoints::Layout;
use diverlink::session::Decided;
use diverlink::vision::capture::Next as Captured;
use diverlink::vision::{
    self, AnnotatedWriter, Annotation, Capture, CaptureStats, Extractor, FrameSource, Mode, PipelineOptions,
    SourceSpec,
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
        stop: &Stop,
    ) -> anyhow::Result<Option<VideoFeed>> {
        let spec = SourceSpec::parse(spec);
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

    /// The capture's counters (live sources).
    pub fn capture_stats(&self) -> Option<CaptureStats> {
        match &self.input {
            Input::Recorded(_) => None,
            Input::Live { capture, .. } => Some(capture.stats()),
        }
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

    /// Draw the last frame read with its keypoints, the latest decision and votes, the mission state and
    /// the command, and append it to `--annotate`.
    pub fn annotate(
        &mut self,
        frame: &diverlink::Frame,
        decided: Option<&Decided>,
        state: &str,
        status: &str,
    ) -> anyhow::Result<()> {
        if self.annotate.is_none() {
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
        let Some(path) = &self.annotate else {
            return Ok(());
        };
        if self.writer.is_none() {
            let (w, h) = (self.bgr.cols(), self.bgr.rows());
            let writer = AnnotatedWriter::create(path, self.fps(), w, h)
                .with_context(|| format!("--annotate {}", path.display()))?;
            self.writer = Some(writer);
        }
        vision::draw_annotation(&mut self.bgr, a).context("drawing the annotation")?;
        if let Some(w) = self.writer.as_mut() {
            w.write(&self.bgr)
                .with_context(|| format!("writing {}", path.display()))?;
        }
        Ok(())
    }

    /// Close the annotated video; returns the frames written.
    pub fn finish(self) -> anyhow::Result<Option<u64>> {
        match self.writer {
            Some(w) => Ok(Some(w.finish().context("closing the annotated video")?)),
            None => Ok(None),
        }
    }
}
