//! Keypoints -> engine -> mission -> MAVLink with the library alone: a control session on the default
//! bundle drives a BlueROV2 (or `tests/peers/vehicle.py`) from a recording or a synthetic diver.
//!
//! `cargo run --release --example keypoints_to_mavlink -- [RECORDING.npy|CLIP_DIR] [ADDRESS]`
//! (default address: udpin:0.0.0.0:14550, where the vehicle's MAVLink stream arrives).

use std::time::{Duration, Instant};

use diverlink::ardusub::{Link, Mode};
use diverlink::config::{Config, LinkConfig};
use diverlink::fsm::{MissionConfig, Operator};
use diverlink::sdg11::Keypoints;
use diverlink::session::{Input, LinkVehicle, Session};
use diverlink::synth::{SynthOptions, synth_recording};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let (frames, fps) = match args.next() {
        Some(path) => Keypoints::read(path.as_ref()).map(|k| (k.frames, k.fps))?,
        None => (synth_recording(&SynthOptions::default(), 0).frames(diverlink::Layout::Holistic), 30.0),
    };
    let mut link = LinkConfig::default();
    link.address = args.next().unwrap_or(link.address);
    let mut vehicle = LinkVehicle::new(Link::connect(&link.address, link.options()?)?);
    vehicle.wait_for_vehicle(Duration::from_secs(30))?;
    vehicle.engage(Mode::AltHold, true)?;
    // The bundle's tuned engine config and the built-in mission, checked against each other on STOP.
    let engine = Config::for_engine(None, None)?;
    let mut session = Session::with_engine(None, engine, MissionConfig::default(), vehicle)?;
    session.operator(Operator::Start);
    let t0 = Instant::now();
    for (i, frame) in frames.iter().enumerate() {
        let t = i as f64 / fps;
        std::thread::sleep(Duration::from_secs_f64(t).saturating_sub(t0.elapsed()));
        let step = session.step(t, Input::Frame(frame))?;
        if let Some(d) = step.decision.as_ref().filter(|d| d.fired) {
            println!("{t:6.2}s  {:<9} -> {:<18} {:?}", d.gesture, step.state, step.sent);
        }
    }
    session.shut_down()?; // neutral, then disarm (also on drop, on an early return)
    Ok(())
}
