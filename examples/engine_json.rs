//! The Rust side of the bindings' tests and timings (bindings/python/tests, scripts/bench-bindings.py):
//! the engine called directly on the same frames.
//!
//! `engine_json write FRAMES.npy [N]`: writes the first N frames (default 900) of synthetic recording 0,
//! shape (N, F) float64, and prints each decision of the default bundle's engine on them at 30 FPS as one
//! JSON line. `engine_json bench FRAMES.npy PASSES`: pushes the file's frames PASSES times (a fresh
//! stream per pass) and prints the time per frame, `{"ns_per_frame": .., "ns_per_frame_with_conversion":
//! ..}`, the second building each frame from its raw values as a binding does.

use std::path::Path;
use std::time::Instant;

use diverlink::config::Config;
use diverlink::default_bundle_dir;
use diverlink::engine::Engine;
use diverlink::keypoints::Frame;
use diverlink::recognisers::Bundle;
use diverlink::sdg11::{npy::read_npy, write_values_npy};
use diverlink::synth::{SynthOptions, synth_recording};

const FPS: f64 = 30.0;

fn engine() -> Result<Engine, Box<dyn std::error::Error>> {
    let bundle = Bundle::load(&default_bundle_dir())?;
    Ok(Engine::new(&bundle, Config::for_bundle(&bundle)?)?)
}

fn write(path: &Path, n: usize) -> Result<(), Box<dyn std::error::Error>> {
    let mut engine = engine()?;
    let recording = synth_recording(&SynthOptions::default(), 0);
    let frames = recording.frames(engine.layout());
    let frames = &frames[..n.min(frames.len())];
    let values: Vec<f64> = frames
        .iter()
        .flat_map(|f| f.values().iter().map(|v| *v as f64))
        .collect();
    write_values_npy(path, &[frames.len(), engine.layout().len()], &values)?;
    for (i, f) in frames.iter().enumerate() {
        if let Some(d) = engine.push(f, i as f64 / FPS)? {
            println!("{}", serde_json::to_string(&d)?);
        }
    }
    Ok(())
}

fn bench(path: &Path, passes: usize) -> Result<(), Box<dyn std::error::Error>> {
    let array = read_npy(path, &path.display().to_string())?;
    let width = *array.shape.last().ok_or("a 0-D array")?;
    let raw: Vec<&[f64]> = array.data.chunks_exact(width).collect();
    let frames: Vec<Frame> = raw
        .iter()
        .map(|v| Frame::from_values(v))
        .collect::<Result<_, _>>()?;
    let mut engine = engine()?;
    let mut time = |convert: bool| -> Result<f64, Box<dyn std::error::Error>> {
        let start = Instant::now();
        for _ in 0..passes {
            engine.reset_stream();
            for (i, (f, v)) in frames.iter().zip(&raw).enumerate() {
                let t = i as f64 / FPS;
                let d = if convert {
                    engine.push(&Frame::from_values(v)?, t)?
                } else {
                    engine.push(f, t)?
                };
                std::hint::black_box(d);
            }
        }
        Ok(start.elapsed().as_nanos() as f64 / (passes * frames.len()) as f64)
    };
    time(false)?; // warm-up: caches, page faults, the CPU's clock
    let direct = time(false)?;
    let converted = time(true)?;
    println!("{{\"ns_per_frame\": {direct:.1}, \"ns_per_frame_with_conversion\": {converted:.1}}}");
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.iter().map(String::as_str).collect::<Vec<_>>()[..] {
        ["write", path] => write(Path::new(path), 900),
        ["write", path, n] => write(Path::new(path), n.parse()?),
        ["bench", path, passes] => bench(Path::new(path), passes.parse()?),
        _ => Err("usage: engine_json write FRAMES.npy [N] | engine_json bench FRAMES.npy PASSES".into()),
    }
}
