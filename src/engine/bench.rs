//! Per-frame engine latency, for the criterion benchmark and `diverlink bench` (key `engine`).

use std::time::{Duration, Instant};

use crate::config::Config;
use crate::keypoints::{Frame, Layout};
use crate::recognisers::Bundle;

use super::{Engine, EngineError};

/// A deterministic moving diver (every part present) for timing; the values only need to be plausible.
pub fn synthetic_frames(layout: Layout, n: usize) -> Vec<Frame> {
    (0..n)
        .map(|i| {
            let mut f = Frame::empty(layout);
            let phase = i as f32 / 15.0;
            for &part in layout.parts() {
                let values: Vec<f32> = (0..part.landmarks() * 3)
                    .map(|k| {
                        0.5 + 0.2 * ((k as f32 * 0.37) + phase).sin() * if k % 3 == 2 { 0.1 } else { 1.0 }
                    })
                    .collect();
                f.set_part(part, &values);
            }
            f
        })
        .collect()
}

/// Latency of `n` calls to [`Engine::push`] at stride 1 (ST-TR + MLP + arbiter every frame), after a
/// warm-up that fills the window. `config`'s stride is forced to 1 and its minimum fill to the window.
pub fn per_frame_latency(bundle: &Bundle, config: &Config, n: usize) -> Result<Vec<Duration>, EngineError> {
    let mut config = config.clone();
    config.window.stride = 1;
    config.window.min_frames = config.window.len;
    let mut engine = Engine::new(bundle, config)?;
    let frames = synthetic_frames(engine.layout(), 97);
    let warm = engine.config().window.len * 2;
    let dt = 1.0 / 30.0;
    for i in 0..warm {
        engine.push(&frames[i % frames.len()], i as f64 * dt)?;
    }
    let mut out = Vec::with_capacity(n);
    for i in warm..warm + n {
        let frame = &frames[i % frames.len()];
        let start = Instant::now();
        let d = engine.push(frame, i as f64 * dt)?;
        out.push(start.elapsed());
        std::hint::black_box(d);
    }
    Ok(out)
}

/// A closure pushing the next synthetic frame at stride 1 into a warmed-up engine, for timing harnesses
/// such as `recognisers::bench::time_calls` (one call = one frame through ST-TR + MLP + arbiter).
pub fn frame_loop(bundle: &Bundle, config: &Config) -> Result<impl FnMut() + Send + use<>, EngineError> {
    let mut config = config.clone();
    config.window.stride = 1;
    config.window.min_frames = config.window.len;
    let mut engine = Engine::new(bundle, config)?;
    let frames = synthetic_frames(engine.layout(), 97);
    let dt = 1.0 / 30.0;
    let warm = engine.config().window.len * 2;
    for i in 0..warm {
        engine.push(&frames[i % frames.len()], i as f64 * dt)?;
    }
    let mut i = warm;
    Ok(move || {
        // A failing model cannot happen on these frames once warm-up succeeded; keep timing regardless.
        let d = engine.push(&frames[i % frames.len()], i as f64 * dt).ok();
        std::hint::black_box(d);
        i += 1;
    })
}
