//! The engine in a control loop: keypoint frames in, debounced gestures out, fail-safe on a stall.
//! Frames come from a synthetic diver here; a live system feeds its extractor's frames instead.
//!
//! `cargo run --release --example control_loop`

use diverlink::config::Config;
use diverlink::default_bundle_dir;
use diverlink::engine::Engine;
use diverlink::recognisers::Bundle;
use diverlink::synth::{SynthOptions, synth_recording};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let bundle = Bundle::load(&default_bundle_dir())?;
    let mut engine = Engine::new(&bundle, Config::for_bundle(&bundle)?)?;
    let recording = synth_recording(&SynthOptions::default(), 0);
    let frames = recording.frames(bundle.layout());
    let fps = 30.0;
    // Simulated clock: the camera drops out for one second two thirds of the way through.
    let dropout = frames.len() * 2 / 3;
    for (i, frame) in frames.iter().enumerate() {
        let t = i as f64 / fps + if i >= dropout { 1.0 } else { 0.0 };
        if i == dropout {
            // The control loop ticks even when no frame comes: a stall means "hold still".
            if let Some(d) = engine.tick(t - 0.2).filter(|d| d.stalled) {
                println!("{:7.2}s  stream stalled: neutral thrust ({:?})", d.t, d.frames);
            }
        }
        if let Some(d) = engine.push(frame, t)?.filter(|d| d.fired) {
            println!(
                "{:7.2}s  {:<9} conf {:.2}  (ST-TR {} {:.2}, MLP {} {:.2}, weights {:.2}/{:.2})",
                d.t, d.gesture, d.confidence, d.sttr.0, d.sttr.1, d.mlp.0, d.mlp.1, d.weights.0, d.weights.1
            );
        }
    }
    println!("{:?}", engine.stats());
    Ok(())
}
