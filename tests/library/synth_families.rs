//! Performance, camera, noise and activity families: the default generation keeps its bytes, every
//! variant of every sign makes valid frames, idle activity is labelled idle, family selection is obeyed.

use sha2::{Digest, Sha256};

use diverlink::keypoints::Layout;
use diverlink::synth::{self, SynthOptions};

/// sha256 over every frame value, missing-file list, onset and segment of a small default set.
fn digest(opts: &SynthOptions) -> String {
    let mut h = Sha256::new();
    for c in synth::synth_clips(opts) {
        for layout in [Layout::Holistic, Layout::Hands] {
            for f in c.frames(layout) {
                for v in f.values() {
                    h.update(v.to_le_bytes());
                }
            }
            for m in c.missing(layout) {
                h.update((*m as u64).to_le_bytes());
            }
        }
        h.update((c.onset as u64).to_le_bytes());
    }
    for layout in [Layout::Holistic, Layout::Hands] {
        for r in synth::recordings(opts, layout) {
            for f in &r.frames {
                for v in f.values() {
                    h.update(v.to_le_bytes());
                }
            }
            for s in &r.segments {
                h.update(format!("{}-{}-{};", s.start, s.end, s.label).as_bytes());
            }
        }
    }
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

#[test]
fn default_generation_keeps_its_bytes() {
    // Computed on the generator before families existed: the default families must reproduce it.
    let opts = SynthOptions {
        seed: 11,
        clips_per_class: 2,
        divers: 3,
        streams: 2,
        stream_secs: (20.0, 30.0),
        ..SynthOptions::default()
    };
    assert_eq!(
        digest(&opts),
        "cb98607825ac3c2f0728a027e605b9929e48db8974d7a5b821fde9f32ee372a5"
    );
    // And the README's quick-start test set (`diverlink eval` without data).
    assert_eq!(
        digest(&diverlink::eval::protocol::synthetic_test_options()),
        "14eb6ca0980f26636eee2ae8ab9fb2ec70b0c268bc5022d41ae421db3031d7b8"
    );
}

fn families(spec: &str) -> diverlink::synth::Families {
    diverlink::synth::Families::parse(spec).unwrap()
}

fn set(spec: &str, seed: u64) -> SynthOptions {
    SynthOptions {
        seed,
        clips_per_class: 3,
        divers: 3,
        streams: 3,
        stream_secs: (30.0, 40.0),
        families: families(spec),
        negatives: 4,
        ..SynthOptions::default()
    }
}

#[test]
fn family_generators_are_deterministic() {
    let o = set("all", 5);
    assert_eq!(digest(&o), digest(&o));
    let single = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let one = single.install(|| {
        (
            synth::synth_clips(&o),
            (0..o.streams)
                .map(|i| synth::synth_recording(&o, i))
                .collect::<Vec<_>>(),
        )
    });
    let many = (
        synth::synth_clips(&o),
        (0..o.streams)
            .map(|i| synth::synth_recording(&o, i))
            .collect::<Vec<_>>(),
    );
    assert_eq!(one, many);
    assert_ne!(digest(&o), digest(&set("all", 6)));
    // Another family selection changes the frames, not the divers nor the onsets.
    let a = synth::synth_clips(&set("train", 5));
    let b = synth::synth_clips(&set("holdout", 5));
    assert!(
        a.iter()
            .zip(&b)
            .all(|(x, y)| x.diver == y.diver && x.onset == y.onset)
    );
    assert!(a.iter().zip(&b).all(|(x, y)| x.holistic != y.holistic));
}

mod forms {
    use diverlink::Gesture;
    use diverlink::keypoints::{Layout, Part};
    use diverlink::synth::body::{self, Diver};
    use diverlink::synth::camera::{self, View, ViewRanges};
    use diverlink::synth::degrade::{self, Degrade, Profile};
    use diverlink::synth::gestures::{self, Style};
    use diverlink::synth::hand::V3;
    use diverlink::synth::timeline::{Action, Span, Timeline};
    use diverlink::synth::variants::{Form, Performance};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    const FRAMES: usize = 75;

    fn perform(st: &Style, g: Gesture) -> Timeline {
        Timeline {
            spans: vec![
                Span {
                    action: Action::Idle,
                    start: 0.0,
                    style: st.clone(),
                },
                Span {
                    action: Action::Sign(g),
                    start: 0.3,
                    style: st.clone(),
                },
            ],
            phase: [0.1, 0.2, 0.3, 0.4],
        }
    }

    /// Wrist of the signing arm(s), frame by frame.
    fn wrists(d: &Diver, tl: &Timeline, g: Gesture, st: &Style) -> Vec<V3> {
        let slot = gestures::signing_side(g, d, st).map_or(1, |s| s.slot());
        (0..FRAMES)
            .map(|k| tl.state_at(d, k as f64 / 30.0).arms[slot].wrist)
            .collect()
    }

    #[test]
    fn every_form_of_every_sign_makes_valid_frames() {
        let mut rng = ChaCha8Rng::seed_from_u64(21);
        let divers: Vec<Diver> = (0..3).map(|i| Diver::sample(i, &mut rng)).collect();
        let ranges = ViewRanges::default();
        for g in Gesture::SDG11 {
            for &form in Form::of(g) {
                for (k, d) in divers.iter().enumerate() {
                    let base = Style::sample(d, &mut rng);
                    let perf = Performance {
                        form,
                        other_hand: k == 1,
                        reps: (k == 2).then_some(1),
                        speed: 1.0,
                        amp: 1.0,
                        reach: 1.0,
                    };
                    let st = base.clone().with_performance(Some(perf));
                    assert_eq!(st.form(g), form);
                    let tl = perform(&st, g);
                    let chest = V3::new(0.0, -0.75 * d.torso, 0.0);
                    let view = View::sample(&mut rng, &ranges, chest);
                    let rendered: Vec<camera::Rendered> = (0..FRAMES)
                        .map(|f| {
                            let t = f as f64 / 30.0;
                            let sk = body::skeleton(d, &tl.state_at(d, t));
                            for p in sk.pose.iter().chain(sk.hands.iter().flatten()) {
                                assert!(p.iter().all(|v| v.is_finite()), "{} frame {f}", form.id(g));
                            }
                            camera::render(&view, &sk, t)
                        })
                        .collect();
                    let frames = degrade::extract(
                        &rendered,
                        Layout::Holistic,
                        &Profile::new(Degrade::Clean, Layout::Holistic),
                        None,
                        &mut rng,
                    );
                    assert_eq!(frames.len(), FRAMES);
                    let id = form.id(g);
                    assert!(
                        frames.iter().all(|f| f.values().iter().all(|v| v.is_finite())),
                        "{id}"
                    );
                    assert!(frames.iter().all(|f| f.is_present(Part::Pose)), "{id}: pose lost");
                    // The signing hand stays in view and in front of the body, not behind the back.
                    let slot = gestures::signing_side(g, d, &st).map_or(1, |s| s.slot());
                    let part = [Part::LeftHand, Part::RightHand][slot];
                    let seen = frames.iter().filter(|f| f.is_present(part)).count();
                    assert!(
                        seen * 2 > FRAMES,
                        "{id} (diver {k}): hand seen in {seen} of {FRAMES} frames"
                    );
                    let w = wrists(d, &tl, g, &st);
                    let sh = d.shoulder(0.0);
                    for p in &w[15..] {
                        assert!((p - sh).norm() < d.reach() + 0.15, "{id}: wrist out of reach");
                        assert!(p.z < 0.2, "{id}: wrist behind the back ({p:?})");
                    }
                }
            }
        }
    }

    #[test]
    fn forms_differ_from_the_classic_form_and_repetitions_end() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let d = Diver::sample(0, &mut rng);
        let base = Style::sample(&d, &mut rng);
        for g in Gesture::SDG11 {
            let classic_form = base.form(g);
            for &form in Form::of(g).iter().filter(|f| **f != classic_form) {
                let perf = Performance {
                    form,
                    other_hand: false,
                    reps: None,
                    speed: 1.0,
                    amp: 1.0,
                    reach: 1.0,
                };
                let st = base.clone().with_performance(Some(perf));
                let tl = perform(&st, g);
                let arms = |t: f64| tl.state_at(&d, t).arms;
                let ctl = perform(&base, g);
                // Hand shape or wrist path: something must differ from the classic performance.
                let differs = (15..FRAMES).any(|k| {
                    let t = k as f64 / 30.0;
                    let (a, b) = (arms(t), ctl.state_at(&d, t).arms);
                    (0..2).any(|s| {
                        (a[s].wrist - b[s].wrist).norm() > 0.02
                            || a[s]
                                .shape
                                .flex
                                .iter()
                                .zip(b[s].shape.flex)
                                .any(|(x, y)| (x - y).abs() > 0.1)
                            || (a[s].f - b[s].f).norm() > 0.2
                            || (a[s].n - b[s].n).norm() > 0.2
                    })
                });
                assert!(differs, "{} looks like {}", form.id(g), classic_form.id(g));
                if form.cycle().is_some() {
                    // One repetition, then the hand holds still.
                    let once = base.clone().with_performance(Some(Performance {
                        reps: Some(1),
                        ..perf
                    }));
                    let w = wrists(&d, &perform(&once, g), g, &once);
                    let tail = &w[w.len() - 10..];
                    let moved: f64 = tail.windows(2).map(|p| (p[1] - p[0]).norm()).sum();
                    let cycle_s = form.cycle().unwrap() * once.period / once.speed;
                    if 0.3 + 0.4 + cycle_s < (FRAMES - 10) as f64 / 30.0 {
                        assert!(
                            moved < 0.05,
                            "{}: still moving after one repetition ({moved})",
                            form.id(g)
                        );
                    }
                }
            }
        }
    }
}

mod selection {
    use std::collections::BTreeSet;

    use diverlink::Gesture;
    use diverlink::sdg11::{self, LoadOptions};
    use diverlink::synth::activity::ActivityFamily;
    use diverlink::synth::families::{CameraFamily, PerformanceFamily};
    use diverlink::synth::{self, Degrade, Families, SynthOptions};

    fn opts(spec: &str) -> SynthOptions {
        SynthOptions {
            seed: 3,
            clips_per_class: 4,
            divers: 3,
            streams: 4,
            stream_secs: (40.0, 50.0),
            families: Families::parse(spec).unwrap(),
            negatives: 6,
            ..SynthOptions::default()
        }
    }

    #[test]
    fn idle_activity_is_labelled_idle_in_memory_and_on_disk() {
        let o = opts("all");
        let dir = tempfile::tempdir().unwrap();
        synth::generate(dir.path(), &o).unwrap();
        let mut seen = BTreeSet::new();
        for i in 0..o.streams {
            let r = synth::synth_recording(&o, i);
            let csv = dir
                .path()
                .join("holistic/streams")
                .join(format!("{}.csv", r.name));
            let npy = csv.with_extension("npy");
            let read = sdg11::read_recording(&npy, &csv).unwrap();
            assert_eq!(read.segments, r.segments);
            let label_at = |f: usize| {
                read.segments
                    .iter()
                    .find(|s| f >= s.start && f < s.end)
                    .map(|s| s.label)
            };
            for span in r.actions.iter().filter(|s| s.kind != "sign") {
                if span.kind == "activity" {
                    seen.insert(span.family.unwrap());
                }
                for f in span.start..span.end {
                    assert_eq!(
                        label_at(f),
                        Some(Gesture::None),
                        "{} {} frame {f}",
                        r.name,
                        span.name
                    );
                }
            }
            for span in r.actions.iter().filter(|s| s.kind == "sign") {
                assert_ne!(label_at(span.start), Some(Gesture::None), "{}", span.name);
            }
        }
        assert_eq!(seen.len(), 3, "activity families seen: {seen:?}");
        // Negative clips are NONE clips, on disk too.
        let ds = sdg11::load(&dir.path().join("holistic"), &LoadOptions::default()).unwrap();
        let none = ds.clips.iter().filter(|c| c.label == Gesture::None).count();
        assert_eq!(none, o.negatives);
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.path().join("families.json")).unwrap())
                .unwrap();
        assert_eq!(json["clips"].as_array().unwrap().len(), 11 * 4 + 6);
        assert!(json["clips"][11 * 4]["activity"].is_string());
    }

    #[test]
    fn a_selection_generates_only_its_families() {
        let o = opts("perf=b/camera=near,above/noise=flicker/activity=lookalike");
        let clips = synth::synth_clips(&o);
        let mut cameras = BTreeSet::new();
        for c in &clips {
            assert_eq!(c.families.performance, PerformanceFamily::B);
            assert!(matches!(
                c.families.camera,
                CameraFamily::Near | CameraFamily::Above
            ));
            cameras.insert(c.families.camera);
            assert_eq!(c.families.noise, Degrade::Flicker);
            match c.gesture {
                Gesture::None => {
                    assert_eq!(c.activity.unwrap().family(), ActivityFamily::LookAlike);
                }
                g => {
                    let form = c.form.unwrap();
                    assert_eq!(form.family(), PerformanceFamily::B, "{}", form.id(g));
                    assert_eq!(c.performance.unwrap().form, form);
                }
            }
        }
        assert_eq!(cameras.len(), 2, "both cameras drawn");
        for i in 0..o.streams {
            let r = synth::synth_recording(&o, i);
            assert!(matches!(r.camera, CameraFamily::Near | CameraFamily::Above));
            assert_eq!(r.noise, Degrade::Flicker);
            for s in &r.actions {
                match s.kind {
                    "sign" => assert_eq!(s.family, Some("b"), "{}", s.name),
                    "activity" => assert_eq!(s.family, Some("lookalike"), "{}", s.name),
                    _ => {}
                }
            }
        }
        // The classic selection draws classic performances only.
        let c = opts("classic");
        for clip in synth::synth_clips(&SynthOptions {
            negatives: 0,
            ..c.clone()
        }) {
            assert_eq!(clip.families.performance, PerformanceFamily::Classic);
            assert!(clip.performance.is_none() && clip.form.unwrap().is_classic());
        }
        assert!(
            (0..c.streams)
                .flat_map(|i| synth::synth_recording(&c, i).actions)
                .all(|s| s.kind != "activity")
        );
    }
}
