//! Live keypoints for `diverlink run` (feature `video`): frames from a video file, camera, image folder
//! or GStreamer pipeline through the MediaPipe extractor, and the annotated video out.

use std::path::{Path, PathBuf};

use anyhow::Context;
use diverlink::keypoints::Layout;
use diverlink::vision::{
    self, AnnotatedWriter, Annotation, Extractor, FrameSource, Mode, PipelineOptions, SourceSpec,
};
use opencv::core::Mat;

use super::decisions::Decided;
use opencv::prelude::*;

/// Frames read and turned into keypoints one at a time, as they arrive.
pub struct VideoFeed {
    source: FrameSource,
    extractor: Extractor,
    bgr: Mat,
    annotate: Option<PathBuf>,
    writer: Option<AnnotatedWriter>,
}

impl VideoFeed {
    /// Open `spec` and an extractor whose layout matches the engine's (`layout`).
    pub fn open(
        spec: &str,
        layout: Layout,
        models: Option<&Path>,
        annotate: Option<&Path>,
    ) -> anyhow::Result<VideoFeed> {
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
        let source = FrameSource::open(spec).context("--source")?;
        let extractor = Extractor::new(mode, opts).context("loading the keypoint extractor")?;
        Ok(VideoFeed {
            source,
            extractor,
            bgr: Mat::default(),
            annotate: annotate.map(Path::to_path_buf),
            writer: None,
        })
    }

    pub fn fps(&self) -> f64 {
        self.source.fps()
    }

    pub fn describe(&self) -> String {
        self.source.spec().to_string()
    }

    pub fn frame_count(&self) -> Option<u64> {
        self.source.frame_count()
    }

    /// The next frame's time and keypoints, or None at the end of the source.
    pub fn next_frame(&mut self) -> anyhow::Result<Option<(f64, diverlink::Frame)>> {
        let Some(t) = self
            .source
            .read(&mut self.bgr)
            .context("reading the next video frame")?
        else {
            return Ok(None);
        };
        let ex = self
            .extractor
            .process(&self.bgr, t)
            .with_context(|| format!("extracting keypoints at t = {t:.3} s"))?;
        Ok(Some((t, ex.frame)))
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
            let writer = AnnotatedWriter::create(path, self.source.fps(), w, h)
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
