use super::*;
use crate::keypoints::{Coverage, Layout, Part};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn clip(n: usize) -> Vec<Frame> {
    (0..n)
        .map(|i| {
            let mut f = Frame::empty(Layout::Holistic);
            f.set_part(Part::Pose, &[0.5 + i as f32 * 0.001; 99]);
            if i % 3 != 0 {
                f.set_part(Part::RightHand, &[0.4; 63]);
            }
            f
        })
        .collect()
}

#[test]
fn missing_parts_stay_missing_and_seeded() {
    let c = clip(60);
    let a = Augment::paper();
    let out = a.apply(&c, &mut ChaCha8Rng::seed_from_u64(1));
    assert_eq!(out.len(), 60);
    for f in &out {
        assert!(!f.is_present(Part::LeftHand));
        assert!(f.values()[99..162].iter().all(|v| *v == 0.0));
    }
    assert_eq!(out, a.apply(&c, &mut ChaCha8Rng::seed_from_u64(1)));
    assert_ne!(out, a.apply(&c, &mut ChaCha8Rng::seed_from_u64(2)));
    // Jitter and scale changed the present values.
    assert!(out.iter().zip(&c).any(|(o, i)| o.values()[0] != i.values()[0]));
}

#[test]
fn jitter_has_the_papers_sigma() {
    let c = clip(60);
    let a = Augment {
        jitter_sigma: 0.01,
        ..Augment::none()
    };
    let out = a.apply(&c, &mut ChaCha8Rng::seed_from_u64(3));
    let d: Vec<f32> = out
        .iter()
        .zip(&c)
        .flat_map(|(o, i)| {
            o.values()[..99]
                .iter()
                .zip(&i.values()[..99])
                .map(|(x, y)| x - y)
                .collect::<Vec<_>>()
        })
        .collect();
    let n = d.len() as f32;
    let mean = d.iter().sum::<f32>() / n;
    let sd = (d.iter().map(|x| (x - mean).powi(2)).sum::<f32>() / n).sqrt();
    assert!(
        mean.abs() < 0.001 && (sd - 0.01).abs() < 0.001,
        "mean {mean} sd {sd}"
    );
}

#[test]
fn scale_stays_in_range() {
    let c = clip(10);
    let a = Augment {
        scale_range: Some((0.9, 1.1)),
        ..Augment::none()
    };
    for seed in 0..50 {
        let out = a.apply(&c, &mut ChaCha8Rng::seed_from_u64(seed));
        let s = out[0].values()[0] / c[0].values()[0];
        assert!((0.9..1.1).contains(&s), "{s}");
    }
}

#[test]
fn time_warp_changes_speed_about_the_centre() {
    let c = clip(61);
    let slow = time_warp(&c, 1.1);
    let fast = time_warp(&c, 0.9);
    assert_eq!(slow.len(), 61);
    // Centre frame unchanged; the stretched clip covers less of the source, the compressed more.
    assert_eq!(slow[30].values()[0], c[30].values()[0]);
    let span = |v: &[Frame]| v[60].values()[0] - v[0].values()[0];
    assert!(span(&slow) < span(&c) && span(&fast) > span(&slow));
    assert_eq!(fast[0], c[0]);
}

#[test]
fn dropout_and_duplication() {
    let c = clip(600);
    let a = Augment {
        hand_dropout: Some(HandDropout {
            start_prob: 0.05,
            mean_burst: 8.0,
        }),
        ..Augment::none()
    };
    let out = a.apply(&c, &mut ChaCha8Rng::seed_from_u64(5));
    let before = Coverage::of(&c).right_hand;
    let after = Coverage::of(&out).right_hand;
    assert!(after < before - 0.1, "{before} -> {after}");
    assert!(
        out.iter()
            .zip(&c)
            .all(|(o, i)| o.is_present(Part::Pose) == i.is_present(Part::Pose))
    );
    let d = duplicate_15fps(&c);
    assert_eq!(d[1], c[0]);
    assert_eq!(d[2], c[2]);
    assert_eq!(d[3], c[2]);
}

/// A clip with a pose and a right hand that moves, every value distinct.
fn moving_clip() -> Vec<Frame> {
    (0..60)
        .map(|i| {
            let mut f = Frame::empty(Layout::Holistic);
            let v: Vec<f32> = (0..99)
                .map(|k| 0.3 + ((i * 7 + k * 13) % 97) as f32 / 200.0)
                .collect();
            f.set_part(Part::Pose, &v);
            if i % 3 != 0 {
                let h: Vec<f32> = (0..63)
                    .map(|k| 0.4 + ((i * 5 + k * 11) % 89) as f32 / 300.0)
                    .collect();
                f.set_part(Part::RightHand, &h);
            }
            f
        })
        .collect()
}

fn fingerprint(a: &Augment, c: &[Frame]) -> u64 {
    let mut rng = ChaCha8Rng::seed_from_u64(77);
    let mut h: u64 = 0xcbf29ce484222325;
    for _ in 0..3 {
        for f in a.apply(c, &mut rng) {
            for v in f.values() {
                h = (h ^ v.to_bits() as u64).wrapping_mul(0x100000001b3);
            }
        }
    }
    h
}

#[test]
fn the_paper_and_underwater_recipes_are_bit_for_bit_what_they_were() {
    // Recorded from the recipes before the transfer recipe's steps were added: bundles trained with
    // `--augment paper` (models/default) stay reproducible.
    let c = moving_clip();
    assert_eq!(fingerprint(&Augment::paper(), &c), 0x7b3682c45267925f);
    assert_eq!(fingerprint(&Augment::underwater(), &c), 0x10d219af62281f43);
}

#[test]
fn the_paper_recipe_is_described_as_bundles_always_recorded_it() {
    // models/default/bundle.json, sttr.training.augment.
    assert_eq!(
        Augment::paper().describe(),
        "Augment { jitter_sigma: 0.01, scale_range: Some((0.9, 1.1)), time_warp_factors: [0.9, 1.1], \
         time_warp_prob: 1.0, hand_dropout: None, duplicate_prob: 0.0 }"
    );
    let t = Augment::transfer().describe();
    for part in [
        "mirror_prob: 0.5",
        "max_change: 0.12",
        "max_roll_deg: 20.0",
        "range: (0.7, 1.4)",
        "relative_jitter: 0.05",
    ] {
        assert!(t.contains(part), "{part} in {t}");
    }
}

#[test]
fn mirrored_left_is_right_and_symmetric_signs_keep_their_label() {
    let c = moving_clip();
    let a = Augment {
        mirror_prob: 1.0,
        ..Augment::none()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let (out, label) = a.apply_labelled(&c, Gesture::Left, &mut rng);
    assert_eq!(label, Gesture::Right);
    assert_eq!(a.apply_labelled(&c, Gesture::Right, &mut rng).1, Gesture::Left);
    for g in [
        Gesture::Me,
        Gesture::You,
        Gesture::Stop,
        Gesture::Okay,
        Gesture::BuddyUp,
    ] {
        assert_eq!(a.apply_labelled(&c, g, &mut rng).1, g);
    }
    // The right hand is now the left one; without a label nothing is mirrored.
    assert!(
        out.iter()
            .zip(&c)
            .all(|(o, i)| o.is_present(Part::LeftHand) == i.is_present(Part::RightHand))
    );
    assert!(out.iter().all(|o| !o.is_present(Part::RightHand)));
    assert_eq!(a.apply(&c, &mut rng), c);
    // With the default probability about half of the clips are mirrored.
    let t = Augment::transfer();
    let mirrored = (0..400)
        .filter(|_| t.apply_labelled(&c, Gesture::Left, &mut rng).1 == Gesture::Right)
        .count();
    assert!((160..240).contains(&mirrored), "{mirrored} of 400");
}

#[test]
fn the_transfer_recipe_is_seeded_and_keeps_missing_parts_missing() {
    let c = moving_clip();
    let a = Augment::transfer();
    let run = |seed| a.apply_labelled(&c, Gesture::Stop, &mut ChaCha8Rng::seed_from_u64(seed));
    let (out, _) = run(3);
    assert_eq!(out.len(), c.len());
    assert_eq!(run(3), run(3));
    assert_ne!(run(3).0, run(4).0);
    for f in &out {
        // A mirrored clip's hand sits in the left slot; either way one slot only, the other all zeros.
        assert!(!(f.is_present(Part::LeftHand) && f.is_present(Part::RightHand)));
        for part in [Part::LeftHand, Part::RightHand] {
            if !f.is_present(part) {
                let r = Layout::Holistic.range(part).unwrap();
                assert!(f.values()[r].iter().all(|v| *v == 0.0));
            }
        }
        assert!(f.values().iter().all(|v| v.is_finite()));
    }
    // The view moved the diver: the mean pose position changed by more than the noise would.
    let centre = |v: &[Frame]| geometry::clip_centre(v);
    let moved = (0..20)
        .filter(|s| {
            let (o, _) = run(*s);
            let (a, b) = (centre(&o), centre(&c));
            (a[0] - b[0]).abs() + (a[1] - b[1]).abs() > 0.01
        })
        .count();
    assert!(moved >= 15, "{moved} of 20 clips moved");
}

#[test]
fn retime_moves_the_onset() {
    let c = clip(61);
    let later = retime(&c, 1.0, -5.0);
    let earlier = retime(&c, 1.0, 5.0);
    assert_eq!(later[10].values()[0], c[5].values()[0]);
    assert_eq!(earlier[10].values()[0], c[15].values()[0]);
    // The source runs out: edge frames are held.
    assert_eq!(later[0], c[0]);
    assert_eq!(earlier[60], c[60]);
    assert_eq!(retime(&c, 1.1, 0.0), time_warp(&c, 1.1));
}
