use super::*;
use crate::keypoints::Layout;

/// A holistic frame with every landmark at a distinct spot, hands attached at the pose wrists.
fn diver() -> Frame {
    let mut f = Frame::empty(Layout::Holistic);
    let spot = |l: usize, k: usize| ((l * 7 + k * 5) % 13) as f32 / 50.0;
    let mut p: Vec<f32> = (0..33)
        .flat_map(|l| [0.35 + spot(l, 0), 0.3 + spot(l, 1), spot(l, 2) - 0.1])
        .collect();
    p[pose::LEFT_SHOULDER * 3] = 0.6;
    p[pose::RIGHT_SHOULDER * 3] = 0.4;
    f.set_part(Part::Pose, &p);
    for (part, w) in [
        (Part::LeftHand, pose::LEFT_WRIST),
        (Part::RightHand, pose::RIGHT_WRIST),
    ] {
        let h: Vec<f32> = (0..21)
            .flat_map(|l| {
                let d = if l == 0 { 0.0 } else { 0.01 + spot(l, 0) / 8.0 };
                [
                    p[w * 3] + d,
                    p[w * 3 + 1] - d * 0.7,
                    if l == 0 { 0.0 } else { -d / 2.0 },
                ]
            })
            .collect();
        f.set_part(part, &h);
    }
    f
}

fn dist(f: &Frame, (pa, a): (Part, usize), (pb, b): (Part, usize)) -> f32 {
    norm(sub(get(f.part(pa).unwrap(), a), get(f.part(pb).unwrap(), b)))
}

#[test]
fn mirror_exchanges_sides_and_labels() {
    let f = diver();
    let m = f.mirrored();
    let (l, r) = (
        f.landmark(Part::Pose, pose::LEFT_SHOULDER).unwrap(),
        f.landmark(Part::Pose, pose::RIGHT_SHOULDER).unwrap(),
    );
    let ml = m.landmark(Part::Pose, pose::LEFT_SHOULDER).unwrap();
    assert!((ml[0] - (1.0 - r[0])).abs() < 1e-6 && ml[1] == r[1] && ml[2] == r[2]);
    assert!((m.landmark(Part::Pose, pose::RIGHT_SHOULDER).unwrap()[0] - (1.0 - l[0])).abs() < 1e-6);
    // The right hand becomes the left one, attached to the (new) left wrist.
    let rh = f.landmark(Part::RightHand, 8).unwrap();
    let ml8 = m.landmark(Part::LeftHand, 8).unwrap();
    assert!((ml8[0] - (1.0 - rh[0])).abs() < 1e-6 && ml8[1] == rh[1]);
    assert_eq!(
        m.landmark(Part::LeftHand, 0).map(|p| p[0]),
        m.landmark(Part::Pose, pose::LEFT_WRIST).map(|p| p[0])
    );
    // Twice is the identity; the nose stays the nose.
    let back = m.mirrored();
    assert!(
        back.values()
            .iter()
            .zip(f.values())
            .all(|(a, b)| (a - b).abs() < 1e-6)
    );
    assert!(
        (m.landmark(Part::Pose, pose::NOSE).unwrap()[0]
            - (1.0 - f.landmark(Part::Pose, pose::NOSE).unwrap()[0]))
            .abs()
            < 1e-6
    );
    // A missing hand stays missing, in the other slot.
    let mut one = f.clone();
    one.clear_part(Part::LeftHand);
    let m1 = one.mirrored();
    assert!(!m1.is_present(Part::RightHand) && m1.is_present(Part::LeftHand));
    assert_eq!(mirror_label(Gesture::Left), Some(Gesture::Right));
    assert_eq!(mirror_label(Gesture::Right), Some(Gesture::Left));
    for g in [
        Gesture::Me,
        Gesture::You,
        Gesture::Stop,
        Gesture::Okay,
        Gesture::None,
    ] {
        assert_eq!(mirror_label(g), Some(g));
    }
}

#[test]
fn a_roll_and_a_move_keep_every_bone_length_and_a_scale_scales_them() {
    let f = diver();
    let bones = [
        ((Part::Pose, pose::LEFT_SHOULDER), (Part::Pose, pose::LEFT_ELBOW)),
        ((Part::Pose, pose::RIGHT_ELBOW), (Part::Pose, pose::RIGHT_WRIST)),
        ((Part::Pose, pose::LEFT_HIP), (Part::Pose, pose::RIGHT_SHOULDER)),
        ((Part::LeftHand, hand::WRIST), (Part::LeftHand, hand::INDEX_TIP)),
        (
            (Part::RightHand, hand::MIDDLE_MCP),
            (Part::RightHand, hand::MIDDLE_TIP),
        ),
    ];
    for (scale, roll) in [(1.0f32, 0.35f32), (1.0, -0.2), (1.3, 0.3), (0.7, 0.1)] {
        let view = View {
            centre: [0.48, 0.52],
            scale,
            stretch: 1.0,
            roll,
            shift: [0.07, -0.05],
        };
        let mut g = f.clone();
        view.apply(&mut g);
        assert_ne!(g, f);
        for (a, b) in bones {
            let (before, after) = (dist(&f, a, b), dist(&g, a, b));
            assert!(
                (after - scale * before).abs() < 1e-5,
                "{a:?}-{b:?}: {before} -> {after} at scale {scale}"
            );
        }
    }
    // A stretch is not a similarity: it changes lengths (that is what it is for).
    let mut g = f.clone();
    View {
        centre: [0.5, 0.5],
        scale: 1.0,
        stretch: 1.2,
        roll: 0.0,
        shift: [0.0; 2],
    }
    .apply(&mut g);
    let (a, b) = bones[2];
    assert!((dist(&g, a, b) - dist(&f, a, b)).abs() > 1e-3);
}

#[test]
fn a_build_changes_only_the_segment_it_names() {
    let f = diver();
    let arm = |g: &Frame, s: usize, e: usize, w: usize| {
        (
            dist(g, (Part::Pose, s), (Part::Pose, e)),
            dist(g, (Part::Pose, e), (Part::Pose, w)),
        )
    };
    let mut g = f.clone();
    Build {
        shoulders: 1.0,
        upper_arm: 1.0,
        forearm: 1.2,
        hand: 1.0,
    }
    .apply(&mut g);
    let (u0, f0) = arm(&f, pose::LEFT_SHOULDER, pose::LEFT_ELBOW, pose::LEFT_WRIST);
    let (u1, f1) = arm(&g, pose::LEFT_SHOULDER, pose::LEFT_ELBOW, pose::LEFT_WRIST);
    assert!(
        (u1 - u0).abs() < 1e-6 && (f1 - 1.2 * f0).abs() < 1e-5,
        "{u0} {f0} -> {u1} {f1}"
    );
    // The hand went with the wrist and kept its shape.
    for part in [Part::LeftHand, Part::RightHand] {
        let w = if part == Part::LeftHand {
            pose::LEFT_WRIST
        } else {
            pose::RIGHT_WRIST
        };
        let (hw, pw) = (g.landmark(part, 0).unwrap(), g.landmark(Part::Pose, w).unwrap());
        assert!((hw[0] - pw[0]).abs() < 1e-6 && (hw[1] - pw[1]).abs() < 1e-6);
        let tip = ((part, hand::WRIST), (part, hand::INDEX_TIP));
        assert!((dist(&g, tip.0, tip.1) - dist(&f, tip.0, tip.1)).abs() < 1e-6);
    }
    let mut g = f.clone();
    Build {
        shoulders: 1.1,
        upper_arm: 0.9,
        forearm: 1.0,
        hand: 1.15,
    }
    .apply(&mut g);
    let sw = |g: &Frame| {
        dist(
            g,
            (Part::Pose, pose::LEFT_SHOULDER),
            (Part::Pose, pose::RIGHT_SHOULDER),
        )
    };
    assert!((sw(&g) - 1.1 * sw(&f)).abs() < 1e-5);
    let (u2, f2) = arm(&g, pose::RIGHT_SHOULDER, pose::RIGHT_ELBOW, pose::RIGHT_WRIST);
    let (u0, f0) = arm(&f, pose::RIGHT_SHOULDER, pose::RIGHT_ELBOW, pose::RIGHT_WRIST);
    assert!((u2 - 0.9 * u0).abs() < 1e-5 && (f2 - f0).abs() < 1e-5);
    let palm = |g: &Frame| {
        dist(
            g,
            (Part::RightHand, hand::WRIST),
            (Part::RightHand, hand::MIDDLE_MCP),
        )
    };
    assert!((palm(&g) - 1.15 * palm(&f)).abs() < 1e-5);
    // Without a pose the hands still change size, about their wrist.
    let mut h = f.to_hands();
    let wrist = h.landmark(Part::LeftHand, 0).unwrap();
    Build {
        shoulders: 1.0,
        upper_arm: 1.0,
        forearm: 1.0,
        hand: 0.8,
    }
    .apply(&mut h);
    assert_eq!(h.landmark(Part::LeftHand, 0).unwrap(), wrist);
    let palm_l = |g: &Frame| {
        dist(
            g,
            (Part::LeftHand, hand::WRIST),
            (Part::LeftHand, hand::MIDDLE_MCP),
        )
    };
    assert!((palm_l(&h) - 0.8 * palm_l(&f)).abs() < 1e-5);
}

#[test]
fn relative_jitter_follows_the_part_size() {
    use rand::SeedableRng;
    let f = diver();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
    let (mut pose_d, mut hand_d) = (Vec::new(), Vec::new());
    for _ in 0..200 {
        let mut g = f.clone();
        jitter_relative(&mut g, 0.05, &mut rng);
        pose_d.push(g.values()[0] - f.values()[0]);
        hand_d.push(g.values()[99 + 30] - f.values()[99 + 30]);
    }
    let sd = |d: &[f32]| (d.iter().map(|x| x * x).sum::<f32>() / d.len() as f32).sqrt();
    let pose_size = part_size(Part::Pose, f.part(Part::Pose).unwrap());
    let hand_size = part_size(Part::LeftHand, f.part(Part::LeftHand).unwrap());
    assert!(
        (sd(&pose_d) / (0.05 * pose_size) - 1.0).abs() < 0.15,
        "{} vs {}",
        sd(&pose_d),
        0.05 * pose_size
    );
    assert!(
        (sd(&hand_d) / (0.05 * hand_size) - 1.0).abs() < 0.15,
        "{} vs {}",
        sd(&hand_d),
        0.05 * hand_size
    );
}
