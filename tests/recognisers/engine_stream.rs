//! The engine on the committed default bundle: streaming a synthetic recording, bad input, stalls,
//! config reloads and clip scores. (Windowing details are unit-tested with tiny classifiers.)

use diverlink::config::{Config, FusionMethod};
use diverlink::default_bundle_dir;
use diverlink::engine::Engine;
use diverlink::gesture::Gesture;
use diverlink::keypoints::{Frame, Part};
use diverlink::recognisers::Bundle;
use diverlink::synth::{SynthOptions, synth_recording};

fn bundle() -> Bundle {
    Bundle::load(&default_bundle_dir()).expect("default bundle")
}

fn config(b: &Bundle) -> Config {
    let mut c = Config::for_bundle(b).unwrap();
    // Debug builds run the models slowly: fewer ST-TR calls, same logic.
    c.window.stride = 20;
    c
}

#[test]
fn streams_a_recording_with_sane_decisions() {
    let b = bundle();
    let mut e = Engine::new(&b, config(&b)).unwrap();
    let rec = synth_recording(&SynthOptions::default(), 0);
    let frames = &rec.frames(b.layout())[..240];
    let mut decisions = Vec::new();
    for (i, f) in frames.iter().enumerate() {
        if let Some(d) = e.push(f, i as f64 / 30.0).unwrap() {
            decisions.push(d);
        }
    }
    let c = e.config().window.clone();
    assert_eq!(decisions.len(), (frames.len() - c.min_frames) / c.stride + 1);
    for d in &decisions {
        assert!(
            d.confidence.is_finite() && (0.0..=1.0).contains(&d.confidence),
            "{d:?}"
        );
        assert!((0.0..=1.0).contains(&d.sttr.1) && (0.0..=1.0).contains(&d.mlp.1));
        assert!(d.weights.0 >= 0.0 && d.weights.1 >= 0.0 && d.weights.0 + d.weights.1 <= 1.0 + 1e-5);
        assert!(d.frames.end - d.frames.start <= 60 && !d.stalled);
        assert!((0.0..=1.0).contains(&d.coverage.pose));
        assert!(!d.fired || d.gesture != Gesture::None);
    }
    let s = e.stats();
    assert_eq!(s.frames_accepted, 240);
    assert_eq!(s.sttr_runs as usize, decisions.len());
}

#[test]
fn an_empty_scene_never_fires_and_a_stall_is_reported() {
    let b = bundle();
    let mut e = Engine::new(&b, config(&b)).unwrap();
    let empty = Frame::empty(b.layout());
    for i in 0..200 {
        if let Some(d) = e.push(&empty, i as f64 / 30.0).unwrap() {
            assert!(!d.fired && d.gesture == Gesture::None, "{d:?}");
        }
    }
    assert_eq!(e.stats().empty_frames, 200);
    let t = 199.0 / 30.0;
    assert!(e.tick(t + 0.1).is_none());
    let d = e.tick(t + 2.0).expect("stalled");
    assert!(d.stalled && d.gesture == Gesture::None);
}

#[test]
fn nan_and_disordered_frames_are_counted() {
    let b = bundle();
    let mut e = Engine::new(&b, config(&b)).unwrap();
    let rec = synth_recording(&SynthOptions::default(), 1);
    let frames = rec.frames(b.layout());
    let mut bad = frames[0].clone();
    bad.set_part(Part::RightHand, &[f32::NAN; 63]);
    e.push(&frames[0], 0.0).unwrap();
    e.push(&bad, 0.04).unwrap();
    e.push(&frames[1], 0.02).unwrap();
    e.push(&frames[2], f64::INFINITY).unwrap();
    let s = e.stats();
    assert_eq!(
        (
            s.non_finite_parts,
            s.out_of_order,
            s.bad_timestamps,
            s.frames_accepted
        ),
        (1, 1, 1, 2)
    );
}

#[test]
fn reload_keeps_the_window_and_clip_scores_are_distributions() {
    let b = bundle();
    let mut e = Engine::new(&b, config(&b)).unwrap();
    let rec = synth_recording(&SynthOptions::default(), 2);
    let frames = rec.frames(b.layout());
    for (i, f) in frames[..60].iter().enumerate() {
        e.push(f, i as f64 / 30.0).unwrap();
    }
    let mut c = config(&b);
    c.window.stride = 1;
    c.fusion.method = FusionMethod::Average;
    e.set_config(c).unwrap();
    let d = e
        .push(&frames[60], 2.0)
        .unwrap()
        .expect("stride 1: a step on the next frame");
    assert_eq!(d.frames, 1..61, "the full window survived the reload");
    assert_eq!(d.weights, (0.5, 0.5));
    let s = e.classify_clip(&frames[100..160]).unwrap();
    for p in [&s.sttr, &s.mlp, &s.fused] {
        assert_eq!(p.len(), 12);
        let sum: f32 = p.iter().sum();
        assert!(sum == 0.0 || (sum - 1.0).abs() < 1e-4, "{p:?}");
    }
}
