//! The degradations do what they claim: hand coverage lands on its targets (the paper's ~75% Holistic and
//! ~35% Hands in the tank), losses come in bursts, missing parts are zero, 15 FPS footage repeats frames,
//! and recordings carry consistent ground truth.

use std::sync::OnceLock;

use diverlink::keypoints::{Coverage, Frame, Layout, Part};
use diverlink::synth::{self, Degrade, SynthClip, SynthOptions};
use diverlink::{Gesture, Kind};

/// One set per level, shared by the tests of this file (generation is the slow part in debug builds).
fn set(degrade: Degrade) -> &'static [SynthClip] {
    static SETS: [OnceLock<Vec<SynthClip>>; 3] = [OnceLock::new(), OnceLock::new(), OnceLock::new()];
    SETS[degrade as usize].get_or_init(|| {
        synth::synth_clips(&SynthOptions {
            seed: 11,
            clips_per_class: 20,
            divers: 6,
            degrade,
            ..Default::default()
        })
    })
}

fn coverage(clips: &[SynthClip], layout: Layout) -> Coverage {
    Coverage::of(clips.iter().flat_map(|c| c.frames(layout)))
}

fn close(found: f64, want: f64, tol: f64, what: &str) {
    assert!(
        (found - want).abs() <= tol,
        "{what}: coverage {found:.3}, expected {want} +- {tol}"
    );
}

#[test]
fn tank_reaches_the_papers_hand_coverage() {
    let clips = set(Degrade::Tank);
    let h = coverage(clips, Layout::Holistic);
    close(h.left_hand, 0.75, 0.05, "holistic left hand");
    close(h.right_hand, 0.75, 0.05, "holistic right hand");
    close(h.pose, 0.97, 0.03, "holistic pose");
    let s = coverage(clips, Layout::Hands);
    close(s.left_hand, 0.35, 0.05, "hands left hand");
    close(s.right_hand, 0.35, 0.05, "hands right hand");
    assert_eq!(s.pose, 0.0);
}

#[test]
fn murky_is_worse_than_tank_and_clean_is_complete() {
    let murky = set(Degrade::Murky);
    let h = coverage(murky, Layout::Holistic);
    close(h.hands(), 0.55, 0.06, "murky holistic hands");
    close(coverage(murky, Layout::Hands).hands(), 0.22, 0.05, "murky hands");
    assert!(h.pose < 0.93);
    let clean = set(Degrade::Clean);
    let c = coverage(clean, Layout::Holistic);
    assert_eq!(c.pose, 1.0);
    // Only a hand outside the image is lost in clean footage.
    assert!(c.hands() > 0.97, "clean hands {}", c.hands());
    assert!(
        clean
            .iter()
            .all(|c| c.missing[0].is_empty() && c.missing[1].is_empty() && !c.fps15)
    );
}

fn loss_runs(frames: &[Frame], part: Part) -> Vec<usize> {
    let mut runs = Vec::new();
    let mut run = 0;
    for f in frames {
        if f.is_present(part) {
            if run > 0 {
                runs.push(run);
            }
            run = 0;
        } else {
            run += 1;
        }
    }
    runs
}

#[test]
fn hands_drop_out_in_bursts_not_single_frames() {
    let clips = set(Degrade::Tank);
    let runs: Vec<usize> = clips
        .iter()
        .flat_map(|c| loss_runs(&c.hands, Part::RightHand))
        .collect();
    let mean = runs.iter().sum::<usize>() as f64 / runs.len() as f64;
    assert!(mean > 5.0, "mean loss run {mean:.1} frames");
}

#[test]
fn missing_parts_are_zero_and_present_parts_are_not() {
    for clip in set(Degrade::Murky).iter().step_by(3) {
        for layout in [Layout::Holistic, Layout::Hands] {
            for f in clip.frames(layout) {
                for part in layout.parts() {
                    let v = &f.values()[layout.range(*part).unwrap()];
                    if f.is_present(*part) {
                        assert!(v.iter().any(|x| *x != 0.0));
                        assert!(v.iter().all(|x| x.is_finite()));
                    } else {
                        assert!(v.iter().all(|x| *x == 0.0));
                    }
                }
            }
        }
    }
}

#[test]
fn coordinates_are_normalised_image_coordinates() {
    let clips = set(Degrade::Clean);
    let mut xs = Vec::new();
    for c in clips {
        for f in &c.holistic {
            for part in [Part::LeftHand, Part::RightHand] {
                if let Some(v) = f.part(part) {
                    xs.extend(v.chunks_exact(3).map(|p| (p[0], p[1])));
                }
            }
            let p = f.part(Part::Pose).unwrap();
            // Shoulders are always framed.
            for i in [11, 12] {
                assert!((0.0..=1.0).contains(&p[i * 3]) && (0.0..=1.0).contains(&p[i * 3 + 1]));
            }
        }
    }
    let inside = xs
        .iter()
        .filter(|(x, y)| (0.0..=1.0).contains(x) && (0.0..=1.0).contains(y))
        .count();
    assert!(inside as f64 > 0.99 * xs.len() as f64);
}

#[test]
fn tank_has_15_fps_clips_and_missing_files() {
    let clips = set(Degrade::Tank);
    let slow: Vec<&SynthClip> = clips.iter().filter(|c| c.fps15).collect();
    assert!(!slow.is_empty() && slow.len() < clips.len() / 2);
    for c in slow {
        let repeats = c.holistic.windows(2).filter(|w| w[0] == w[1]).count();
        assert!(repeats >= 29, "{} repeats {repeats} frames", c.rel_path());
    }
    let missing: usize = clips.iter().map(|c| c.missing[0].len()).sum();
    assert!(missing > 0 && missing < clips.len());
    assert!(clips.iter().all(|c| !c.missing[0].contains(&0)));
}

#[test]
fn recordings_have_consistent_ground_truth() {
    let opts = SynthOptions {
        seed: 3,
        streams: 2,
        stream_secs: (60.0, 75.0),
        ..Default::default()
    };
    for rec in synth::recordings(&opts, Layout::Holistic) {
        let n = rec.frames.len();
        assert!((60 * 30..=75 * 30).contains(&n), "{} has {n} frames", rec.name);
        assert_eq!(rec.segments[0].start, 0);
        assert_eq!(rec.segments.last().unwrap().end, n);
        for w in rec.segments.windows(2) {
            assert_eq!(w[0].end, w[1].start);
        }
        let signs: Vec<_> = rec.segments.iter().filter(|s| s.label != Gesture::None).collect();
        assert!(signs.len() >= 5, "{} has {} signs", rec.name, signs.len());
        assert!(signs.iter().any(|s| s.label.default_kind() == Kind::Dynamic));
        // Signs are separated by idle or swimming.
        for w in rec.segments.windows(2) {
            assert!(w[0].label == Gesture::None || w[1].label == Gesture::None);
        }
    }
}
