use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::*;
use crate::gesture::Gesture;
use crate::keypoints::Layout;
use crate::synth::{self, SynthOptions};

const W: usize = 60;

/// Synthetic clips of one sign (holistic, tank noise), a few divers.
fn clips(g: Gesture) -> Vec<Vec<Frame>> {
    let opts = SynthOptions {
        seed: 17,
        clips_per_class: 4,
        divers: 3,
        streams: 0,
        classes: vec![g],
        ..SynthOptions::default()
    };
    synth::clips(&opts, Layout::Holistic)
        .into_iter()
        .map(|c| c.frames)
        .collect()
}

fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

fn hand_moved(a: &Frame, b: &Frame) -> bool {
    [Part::LeftHand, Part::RightHand]
        .into_iter()
        .any(|p| a.part(p) != b.part(p))
}

#[test]
fn onset_and_offset_keep_at_most_a_sixth_of_the_clip_beside_a_still_body() {
    let clip = &clips(Gesture::Right)[0];
    let frag = max_fragment(W);
    assert_eq!(frag, 10);
    for seed in 0..40 {
        let on = build(NegativeKind::Onset, clip, Kind::Dynamic, &mut rng(seed)).unwrap();
        // The held frames and the fragment's first frame all come from frame 0.
        let k = W - on.source.iter().rposition(|s| *s == Some(0)).unwrap();
        assert!((1..=frag).contains(&k), "onset keeps {k} frames");
        assert_eq!(on.frames.len(), W);
        assert!(
            on.frames[W - k..] == clip[..k],
            "onset ends with the clip's first frames"
        );
        // A dynamic sign's frame is held as it is.
        assert!(on.frames[..W - k].iter().all(|f| *f == clip[0]));
        let off = build(NegativeKind::Offset, clip, Kind::Dynamic, &mut rng(seed)).unwrap();
        let k = off.source.iter().position(|s| *s == Some(W - 1)).unwrap() + 1;
        assert!(k <= frag, "offset keeps {k} frames");
        assert!(off.frames[..k] == clip[W - k..]);
        assert!(off.frames[k..].iter().all(|f| *f == clip[W - 1]));
    }
}

#[test]
fn frozen_and_stream_start_hold_one_frame_and_pad_the_start() {
    let clip = &clips(Gesture::You)[1];
    for seed in 0..40 {
        let fz = build(NegativeKind::Frozen, clip, Kind::Dynamic, &mut rng(seed)).unwrap();
        let i = fz.source[0].unwrap();
        assert!(fz.source.iter().all(|s| *s == Some(i)));
        assert!(fz.frames.iter().all(|f| *f == clip[i]));
        let ss = build(NegativeKind::StreamStart, clip, Kind::Dynamic, &mut rng(seed)).unwrap();
        let pad = ss.source.iter().take_while(|s| s.is_none()).count();
        assert!((max_fragment(W)..W).contains(&pad), "padding {pad}");
        assert!(ss.frames[..pad].iter().all(Frame::is_empty));
        let i = ss.source[pad].unwrap();
        assert!(ss.source[pad..].iter().all(|s| *s == Some(i)));
        assert!(
            ss.frames[pad..]
                .iter()
                .all(|f| *f == ss.frames[pad] && !f.is_empty())
        );
    }
}

#[test]
fn a_static_signs_still_body_never_shows_its_hand_where_the_sign_was() {
    // A held STOP hand is STOP: every held frame of a static clip has its hands hidden or at rest.
    for clip in clips(Gesture::Stop) {
        for kind in [
            NegativeKind::Onset,
            NegativeKind::Offset,
            NegativeKind::Frozen,
            NegativeKind::StreamStart,
        ] {
            for seed in 0..10 {
                let n = build(kind, &clip, Kind::Static, &mut rng(seed)).unwrap();
                let shown = n
                    .frames
                    .iter()
                    .zip(&n.source)
                    .filter(|(f, s)| {
                        s.is_some_and(|i| {
                            let src = &clip[i];
                            let hand =
                                |x: &Frame| x.is_present(Part::LeftHand) || x.is_present(Part::RightHand);
                            hand(f) && hand(src) && !hand_moved(f, src)
                        })
                    })
                    .count();
                assert!(
                    shown <= max_fragment(W),
                    "{}: {shown} frames show the sign's hand in place",
                    kind.name()
                );
            }
        }
    }
}

#[test]
fn no_negative_keeps_more_than_a_fragment_of_the_clip_in_order() {
    for (g, kind) in [
        (Gesture::FollowMe, Kind::Dynamic),
        (Gesture::Ascend, Kind::Static),
    ] {
        for clip in clips(g) {
            for nk in NegativeKind::ALL {
                if nk == NegativeKind::Rest {
                    continue; // every frame, hands moved: checked below
                }
                for seed in 0..20 {
                    let Some(n) = build(nk, &clip, kind, &mut rng(seed)) else {
                        assert!(!nk.applies_to(kind), "{} not built for {g}", nk.name());
                        continue;
                    };
                    assert_eq!(n.frames.len(), W);
                    assert_eq!(n.kind, nk);
                    let run = longest_run(&n.source);
                    assert!(
                        run <= max_fragment(W),
                        "{} of {g}: {run} frames of the clip in order",
                        nk.name()
                    );
                }
            }
        }
    }
    assert!(
        build(
            NegativeKind::Scrambled,
            &clips(Gesture::Stop)[0],
            Kind::Static,
            &mut rng(1)
        )
        .is_none()
    );
}

#[test]
fn scrambled_keeps_every_frame_once_in_another_order() {
    let clip = &clips(Gesture::BuddyUp)[2];
    for seed in 0..30 {
        let n = build(NegativeKind::Scrambled, clip, Kind::Dynamic, &mut rng(seed)).unwrap();
        let mut idx: Vec<usize> = n.source.iter().map(|s| s.unwrap()).collect();
        assert_ne!(idx, (0..W).collect::<Vec<_>>());
        for (f, i) in n.frames.iter().zip(&idx) {
            assert_eq!(*f, clip[*i]);
        }
        idx.sort();
        assert_eq!(idx, (0..W).collect::<Vec<_>>());
    }
}

#[test]
fn rest_puts_each_wrist_beside_its_hip_and_keeps_the_hand_shape() {
    let clip = &clips(Gesture::Level)[0];
    let n = build(NegativeKind::Rest, clip, Kind::Static, &mut rng(3)).unwrap();
    let mut hands = 0;
    for (f, src) in n.frames.iter().zip(clip) {
        let (Some(p), Some(p0)) = (f.part(Part::Pose), src.part(Part::Pose)) else {
            continue;
        };
        for (k, s) in SIDES.iter().enumerate() {
            let w = pt(p, s.arm.wrist);
            let hip = pt(p0, s.hip);
            let shoulder = pt(p0, s.arm.shoulder);
            let torso = (hip[1] - shoulder[1]).abs();
            assert!(
                (w[1] - hip[1]).abs() <= 0.2 * torso + 1e-4 && w[1] >= hip[1] - 1e-4,
                "side {k}: wrist y {} beside hip y {} (torso {torso})",
                w[1],
                hip[1]
            );
            // The hand moved with its wrist: the same shape, relative to the wrist.
            if let (Some(h), Some(h0)) = (f.part(s.arm.hand), src.part(s.arm.hand)) {
                hands += 1;
                let d: Vec<f32> = (0..3).map(|c| h[c] - h0[c]).collect();
                for l in 0..21 {
                    for c in 0..3 {
                        assert!((h[l * 3 + c] - h0[l * 3 + c] - d[c]).abs() < 1e-5);
                    }
                }
                let wrist_moved: Vec<f32> = (0..3).map(|c| w[c] - pt(p0, s.arm.wrist)[c]).collect();
                for c in 0..2 {
                    assert!((d[c] - wrist_moved[c]).abs() < 1e-5);
                }
            }
        }
    }
    assert!(hands > 10, "{hands} hands checked");
}

#[test]
fn camera_motion_moves_the_whole_body_rigidly() {
    let clip = &clips(Gesture::Left)[0];
    let mut moved = 0;
    for seed in 0..20 {
        let n = build(NegativeKind::CameraMotion, clip, Kind::Dynamic, &mut rng(seed)).unwrap();
        let i = n.source[0].unwrap();
        assert!(n.source.iter().all(|s| *s == Some(i)));
        let dist = |f: &Frame, a: usize, b: usize| {
            let p = f.part(Part::Pose).unwrap();
            let (x, y) = (pt(p, a), pt(p, b));
            ((x[0] - y[0]).powi(2) + ((x[1] - y[1]) * crate::keypoints::normalise::ASPECT).powi(2)).sqrt()
        };
        // Shoulder width over hip width does not change: only the camera moved.
        let ratio = |f: &Frame| {
            dist(f, pose::LEFT_SHOULDER, pose::RIGHT_SHOULDER) / dist(f, pose::LEFT_HIP, pose::RIGHT_HIP)
        };
        let r0 = ratio(&n.frames[0]);
        for f in &n.frames {
            assert!((ratio(f) - r0).abs() < 1e-3 * r0.abs().max(1.0));
        }
        if n.frames[0] != n.frames[W - 1] {
            moved += 1;
        }
    }
    assert!(moved >= 15, "{moved} of 20 windows moved");
}

#[test]
fn every_kind_is_seeded() {
    let clip = &clips(Gesture::Right)[3];
    for kind in NegativeKind::ALL {
        let a = build(kind, clip, Kind::Dynamic, &mut rng(9));
        assert_eq!(
            a,
            build(kind, clip, Kind::Dynamic, &mut rng(9)),
            "{}",
            kind.name()
        );
        let differs = (10..20).any(|s| build(kind, clip, Kind::Dynamic, &mut rng(s)) != a);
        assert!(differs, "{}: the seed changes nothing", kind.name());
    }
}

#[test]
fn a_static_still_frame_has_its_hands_hidden_or_at_rest() {
    for clip in clips(Gesture::Okay) {
        for (seed, f) in clip.iter().enumerate() {
            let s = still(f, Kind::Static, &mut rng(seed as u64));
            let Some(p) = s.part(Part::Pose) else {
                // Nowhere to rest a hand: hidden.
                assert!(!s.is_present(Part::LeftHand) && !s.is_present(Part::RightHand));
                continue;
            };
            for (k, side) in SIDES.iter().enumerate() {
                if s.is_present(side.arm.hand) {
                    let w = pt(p, side.arm.wrist);
                    let hip = pt(f.part(Part::Pose).unwrap(), side.hip);
                    assert!(w[1] >= hip[1] - 1e-4, "side {k}: a shown hand is at rest");
                }
            }
            assert!(still(f, Kind::Dynamic, &mut rng(0)) == *f);
        }
    }
}

#[test]
fn swim_turns_the_body_side_on_and_carries_it_across_with_the_arms_at_rest() {
    let clip = &clips(Gesture::Okay)[0];
    let ratio = |f: &Frame| {
        let p = f.part(Part::Pose).unwrap();
        let d = |a: usize, b: usize| {
            let (x, y) = (pt(p, a), pt(p, b));
            ((x[0] - y[0]).powi(2) + ((x[1] - y[1]) * ASPECT).powi(2)).sqrt()
        };
        d(pose::LEFT_SHOULDER, pose::RIGHT_SHOULDER) / d(pose::LEFT_SHOULDER, pose::LEFT_HIP)
    };
    let mut turned = 0;
    for seed in 0..20 {
        let n = build(NegativeKind::Swim, clip, Kind::Static, &mut rng(seed)).unwrap();
        assert_eq!(n.frames.len(), clip.len());
        let i = n.source[0].unwrap();
        assert!(n.source.iter().all(|s| *s == Some(i)), "one still body");
        // The signing hand is down beside the hip in every frame: OKAY's hand shape is not where OKAY is shown.
        for f in &n.frames {
            let p = f.part(Part::Pose).unwrap();
            for side in &SIDES {
                let (w, hip, sh) = (pt(p, side.arm.wrist), pt(p, side.hip), pt(p, side.arm.shoulder));
                assert!(w[1] > sh[1] + 0.5 * (hip[1] - sh[1]), "a wrist below the waist");
            }
        }
        // Somewhere in the window the body is side-on or prone against how it started or ended.
        let r: Vec<f32> = n.frames.iter().map(ratio).collect();
        let (lo, hi) = r.iter().fold((f32::MAX, 0f32), |(a, b), &v| (a.min(v), b.max(v)));
        if hi / lo > 1.5 {
            turned += 1;
        }
    }
    assert!(turned >= 14, "{turned} of 20 windows turned the body");
}
