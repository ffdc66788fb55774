//! Keypoint extraction frame rate on a video, for the side-by-side with MediaPipe Python
//! (scripts/vision/mediapipe_fps.py).
//!
//!   taskset -c 0 cargo run --release --features video --example vision_fps -- VIDEO --mode holistic
//!
//! Video mode (tracking), one ONNX Runtime thread per model unless `--threads N`; in Holistic the two
//! hands of a frame run on two threads unless `--sequential-hands`. Frames are decoded first; only
//! extraction is timed. Prints one JSON line with the rate and the per-frame p50/p99.

use std::time::Instant;

use diverlink::keypoints::Part;
use diverlink::vision::source::{FrameSource, SourceSpec};
use diverlink::vision::{Extractor, Mode, PipelineOptions};
use opencv::core::Mat;

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let mut video = None;
    let mut mode = Mode::Holistic;
    let mut threads = 1;
    let mut warmup = 5usize;
    let mut static_mode = false;
    let mut parallel_hands = true;
    let mut pose_threads = None;
    while let Some(a) = args.next() {
        match a.as_str() {
            "--mode" => {
                mode = match args.next().as_deref() {
                    Some("hands") => Mode::Hands,
                    Some("holistic") => Mode::Holistic,
                    other => anyhow::bail!("--mode holistic|hands, got {other:?}"),
                }
            }
            "--threads" => {
                threads = args
                    .next()
                    .ok_or_else(|| anyhow::anyhow!("--threads N"))?
                    .parse()?
            }
            "--warmup" => {
                warmup = args
                    .next()
                    .ok_or_else(|| anyhow::anyhow!("--warmup N"))?
                    .parse()?
            }
            "--static" => static_mode = true,
            "--sequential-hands" => parallel_hands = false,
            "--pose-threads" => {
                pose_threads = Some(
                    args.next()
                        .ok_or_else(|| anyhow::anyhow!("--pose-threads N"))?
                        .parse()?,
                )
            }
            _ => video = Some(a),
        }
    }
    let video = video.ok_or_else(|| anyhow::anyhow!("usage: vision_fps VIDEO [--mode holistic|hands]"))?;
    let mut source = FrameSource::open(SourceSpec::File(video.clone().into()))?;
    let mut frames = Vec::new();
    let mut m = Mat::default();
    while let Some(t) = source.read(&mut m)? {
        frames.push((m.clone(), t));
    }
    anyhow::ensure!(!frames.is_empty(), "{video}: no frames");
    let opts = PipelineOptions {
        threads,
        static_image_mode: static_mode,
        parallel_hands,
        pose_threads,
        ..PipelineOptions::default()
    };
    let mut ex = Extractor::new(mode, opts)?;
    let mut times = Vec::new();
    let mut found = [0usize; 3];
    for (i, (frame, t)) in frames.iter().enumerate() {
        let t0 = Instant::now();
        let out = ex.process(frame, *t)?;
        let dt = t0.elapsed().as_secs_f64();
        if i >= warmup {
            times.push(dt);
        }
        for (c, p) in found.iter_mut().zip(Part::ALL) {
            *c += out.frame.is_present(p) as usize;
        }
    }
    let n = frames.len() as f64;
    let total: f64 = times.iter().sum();
    let mut sorted = times.clone();
    sorted.sort_by(f64::total_cmp);
    println!(
        "{}",
        serde_json::json!({
            "peer": "diverlink (ONNX Runtime + OpenCV)",
            "video": video,
            "mode": if mode == Mode::Hands { "hands" } else { "holistic" },
            "threads": threads,
            "parallel_hands": parallel_hands,
            "pose_threads": pose_threads,
            "frames": frames.len(),
            "fps": times.len() as f64 / total,
            "mean_ms": 1000.0 * total / times.len() as f64,
            "median_ms": 1000.0 * sorted[sorted.len() / 2],
            "p99_ms": 1000.0 * sorted[(sorted.len() * 99 / 100).min(sorted.len() - 1)],
            "found": { "pose": found[0] as f64 / n, "left": found[1] as f64 / n, "right": found[2] as f64 / n },
        })
    );
    Ok(())
}
