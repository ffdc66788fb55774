use super::*;
use crate::keypoints::Layout;
use crate::keypoints::layout::pose;
use crate::keypoints::normalise::ASPECT;

/// The index reach of one frame alone (what the step's median shape smooths).
fn index_reach(frame: &Frame, hand: Part) -> Option<f32> {
    reach_ratio(&reach_vectors(frame, hand)?)
}

/// A diver facing the camera (`facing` scales her shoulder width: 1 square on, small side-on), her
/// right hand raised at `wrist` (body lengths from the shoulder midpoint, y down) with its fingers
/// turned `angle` radians from straight up, the left hand hanging; seen through a camera that
/// shifts her by `dx`, scales her by `k` and rolls the picture by `roll`.
fn diver(wrist: [f32; 2], angle: f32, facing: f32, dx: f32, k: f32, roll: f32) -> Frame {
    let width = 0.12 * k;
    let (c, s) = (roll.cos(), roll.sin());
    let centre = [0.5 + dx, 0.3 * ASPECT];
    let img = |b: [f32; 2]| {
        let (x, y) = (b[0] * width, b[1] * width);
        let (x, y) = (x * c - y * s, x * s + y * c);
        [centre[0] + x, (centre[1] + y) / ASPECT, 0.0]
    };
    let mut p = vec![0.0f32; 99];
    let mut put = |l: usize, b: [f32; 2]| p[l * 3..l * 3 + 3].copy_from_slice(&img(b));
    put(pose::LEFT_SHOULDER, [0.5 * facing, 0.0]);
    put(pose::RIGHT_SHOULDER, [-0.5 * facing, 0.0]);
    put(pose::LEFT_HIP, [0.3 * facing, 1.3]);
    put(pose::RIGHT_HIP, [-0.3 * facing, 1.3]);
    let mut f = Frame::empty(Layout::Holistic);
    f.set_part(Part::Pose, &p);
    let hand = |at: [f32; 2], angle: f32| -> Vec<f32> {
        let (c, s) = (angle.cos(), angle.sin());
        (0..21)
            .flat_map(|l| {
                // Landmark l lies along its finger, fingers fanned a little; 0 is the wrist.
                let (len, fan) = if l == 0 {
                    (0.0, 0.0)
                } else {
                    (0.3 + 0.05 * (l % 4) as f32, (l / 4) as f32 * 0.1 - 0.2)
                };
                let (u, v) = (fan * len, -len);
                img([at[0] + u * c - v * s, at[1] + u * s + v * c])
            })
            .collect()
    };
    f.set_part(Part::RightHand, &hand(wrist, angle));
    f.set_part(Part::LeftHand, &hand([0.6, 1.5], 0.0));
    f
}

fn measured(frames: impl Iterator<Item = Frame>) -> Stillness {
    let mut r = HoldRing::new(60);
    for f in frames {
        r.push(&f);
    }
    r.measure()
}

#[test]
fn a_held_hand_is_still_whatever_the_camera_does() {
    let s = measured((0..60).map(|i| {
        let t = i as f32 / 60.0;
        diver(
            [-0.6, 0.3],
            0.1,
            1.0,
            0.2 * t,
            1.0 + 0.8 * t,
            0.4 * (6.0 * t).sin(),
        )
    }));
    assert!(s.hand_motion.unwrap() < 1e-3, "{s:?}");
    assert!(s.turn < 1.01, "{s:?}");
    // The raised (right) hand's index tip, 0.3 along its finger turned 0.1 rad from straight up,
    // stays where it is against the body: at the shoulder line, 0.57 to the side.
    let tip = s.tip.unwrap();
    let want = [-0.6 + 0.3 * 0.1f32.sin(), 0.3 - 0.3 * 0.1f32.cos()];
    assert!(
        (tip[0] - want[0]).abs() < 1e-3 && (tip[1] - want[1]).abs() < 1e-3,
        "{tip:?} against {want:?}"
    );
}

#[test]
fn a_waving_hand_moves_and_the_raised_hand_is_the_one_measured() {
    // Fingers (0.3-0.45 body lengths: a 19 cm hand) swung +-0.8 rad about the wrist at 2 Hz; the
    // hanging left hand stays still. It reads about 0.09-0.1: a third of a second holds two thirds
    // of a swing, and the medians measure the typical spread, not the extremes. That is below the
    // built-in `static_max_hold_motion` (0.15), which detection noise on held signs forces
    // (docs/arbiter.md, "Turn and hold rules, measured"): a wave about the wrist alone is not caught.
    let s = measured((0..60).map(|i| {
        let a = 0.8 * (std::f32::consts::TAU * 2.0 * i as f32 / 30.0).sin();
        diver([-0.6, 0.3], a, 1.0, 0.0, 1.0, 0.0)
    }));
    let m = s.hand_motion.unwrap();
    assert!((0.07..0.13).contains(&m), "{s:?}");
}

#[test]
fn a_few_wild_frames_are_no_movement() {
    // A held hand with two frames of the last ten thrown across the picture (a left/right swap).
    let s = measured((0..60).map(|i| {
        let angle = if i % 10 == 3 || i % 10 == 7 { 2.5 } else { 0.1 };
        diver([-0.6, 0.3], angle, 1.0, 0.0, 1.0, 0.0)
    }));
    assert!(s.hand_motion.unwrap() < 1e-3, "{s:?}");
}

/// A frame holding only a right hand of `shape`, fingers along `f`, palm facing `n` (camera
/// coordinates: x right, y down, z away), its landmarks in metres shown at one image width per
/// metre around the picture's centre, depth as the hand model gives it (relative, same scale as x).
fn hand_frame(shape: &crate::synth::hand::HandShape, f: [f64; 3], n: [f64; 3]) -> Frame {
    use crate::synth::hand::{HandPose, V3, landmarks};
    let pose = HandPose {
        wrist: V3::zeros(),
        f: V3::from(f).normalize(),
        n: V3::from(n).normalize(),
    };
    let v: Vec<f32> = landmarks(&pose, shape, 1.0)
        .iter()
        .flat_map(|p| [0.5 + p.x as f32, 0.5 + p.y as f32 / ASPECT, p.z as f32])
        .collect();
    let mut frame = Frame::empty(Layout::Holistic);
    frame.set_part(Part::RightHand, &v);
    frame
}

#[test]
fn a_pointing_finger_reaches_and_a_fist_does_not_whichever_way_it_points() {
    use crate::synth::hand::HandShape;
    // Pointing up in the picture, and pointing away from the camera (at the signer's own chest, for
    // a diver facing it: the finger is foreshortened to a few pixels but keeps its length in depth).
    for (f, n) in [
        ([0.0, -1.0, 0.0], [0.0, 0.0, 1.0]),
        ([0.0, 0.0, 1.0], [0.0, 1.0, 0.0]),
    ] {
        let reach = |shape: &HandShape| index_reach(&hand_frame(shape, f, n), Part::RightHand).unwrap();
        for shape in [HandShape::POINT, HandShape::FLAT] {
            assert!((1.85..1.95).contains(&reach(&shape)), "{f:?}: {}", reach(&shape));
        }
        // ME's bunched fingertips reach most of the way; a fist folds the finger back on itself.
        assert!((1.5..1.7).contains(&reach(&HandShape::FINGERTIPS)), "{f:?}");
        assert!((0.7..0.85).contains(&reach(&HandShape::FIST)), "{f:?}");
    }
    // A hand not detected, or one whose finger lies outside the picture, gives no reading.
    let mut frame = hand_frame(&HandShape::POINT, [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]);
    assert_eq!(index_reach(&frame, Part::LeftHand), None);
    let mut v = frame.part(Part::RightHand).unwrap().to_vec();
    v[8 * 3] = 1.5;
    frame.set_part(Part::RightHand, &v);
    assert_eq!(index_reach(&frame, Part::RightHand), None);
}

#[test]
fn the_raised_hands_index_reach_is_read_from_its_median_shape() {
    use crate::synth::hand::HandShape;
    // The diver's right hand replaced by one of the shape frame `i` shows, the left out of view.
    let reach_of = |shape_at: &dyn Fn(usize) -> HandShape| {
        measured((0..60).map(|i| {
            let mut f = diver([-0.6, 0.3], 0.1, 1.0, 0.0, 1.0, 0.0);
            let h = hand_frame(&shape_at(i), [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]);
            f.set_part(Part::RightHand, h.part(Part::RightHand).unwrap());
            f.clear_part(Part::LeftHand);
            f
        }))
        .index_reach
        .unwrap()
    };
    // A fist with two frames in ten read as a pointing finger (a mis-fit): still a fist.
    let fist = reach_of(&|i| {
        if i % 10 == 3 || i % 10 == 7 {
            HandShape::POINT
        } else {
            HandShape::FIST
        }
    });
    assert!((0.7..0.85).contains(&fist), "{fist}");
    // And the other way round.
    let point = reach_of(&|i| {
        if i % 10 == 3 || i % 10 == 7 {
            HandShape::FIST
        } else {
            HandShape::POINT
        }
    });
    assert!(point > 1.85, "{point}");
}

#[test]
fn jitter_averages_down_before_the_reach_is_read() {
    use crate::synth::hand::HandShape;
    // A pointing hand whose landmarks jitter by a third of its knuckle distance in every frame,
    // each coordinate independently (a small hand far away in murky water): one frame alone can
    // read anything, the median shape of ten still reaches.
    let clean = hand_frame(&HandShape::POINT, [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]);
    let v = clean.part(Part::RightHand).unwrap().to_vec();
    let knuckle = 0.092f32.hypot(0.027);
    let mut seed = 7u32;
    let mut noise = || {
        // A small LCG: deterministic, no dependency.
        seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        (seed >> 8) as f32 / (1u32 << 24) as f32 - 0.5
    };
    let mut r = HoldRing::new(60);
    let mut single = Vec::new();
    for _ in 0..10 {
        let noisy: Vec<f32> = v.iter().map(|c| c + noise() * knuckle * 0.66).collect();
        let mut f = diver([-0.6, 0.3], 0.1, 1.0, 0.0, 1.0, 0.0);
        f.set_part(Part::RightHand, &noisy);
        f.clear_part(Part::LeftHand);
        single.push(index_reach(&f, Part::RightHand).unwrap());
        r.push(&f);
    }
    let reach = r.measure().index_reach.unwrap();
    let spread =
        single.iter().cloned().fold(f32::MIN, f32::max) - single.iter().cloned().fold(f32::MAX, f32::min);
    assert!(spread > 0.3, "{single:?}");
    assert!(
        (1.6..2.2).contains(&reach),
        "{reach} from frames reading {single:?}"
    );
}

#[test]
fn turning_side_on_is_a_turn_and_a_missing_hand_is_no_evidence() {
    let s = measured((0..60).map(|i| diver([-0.6, 0.3], 0.1, 1.0 - 0.85 * i as f32 / 60.0, 0.0, 1.0, 0.0)));
    assert!(s.turn > 3.0, "{s:?}");
    let mut r = HoldRing::new(60);
    for i in 0..60 {
        let mut f = diver([-0.6, 0.3], i as f32, 1.0, 0.0, 1.0, 0.0);
        f.clear_part(Part::RightHand);
        f.clear_part(Part::LeftHand);
        r.push(&f);
    }
    assert_eq!(r.measure().hand_motion, None);
    r.clear();
    assert_eq!(r.measure(), Stillness::default());
}

#[test]
fn the_highest_tip_needs_both_hands_measured() {
    // Both hands throughout: the raised right hand's tip is the higher one. Then the raised hand lost
    // for the last 6 of 10 frames (seen in 4, under the 5 needed): the hanging left hand alone is
    // measured, and the higher tip is unknown rather than the hanging hand's.
    let mut r = HoldRing::new(60);
    for _ in 0..60 {
        r.push(&diver([-0.6, 0.3], 0.1, 1.0, 0.0, 1.0, 0.0));
    }
    let both = r.measure();
    let higher = both.highest_tip.unwrap();
    assert!(
        higher < 0.5 && (higher - both.tip.unwrap()[1]).abs() < 1e-6,
        "{both:?}"
    );
    for _ in 0..6 {
        let mut f = diver([-0.6, 0.3], 0.1, 1.0, 0.0, 1.0, 0.0);
        f.clear_part(Part::RightHand);
        r.push(&f);
    }
    let one = r.measure();
    assert!(
        one.tip.unwrap()[1] > 1.0,
        "the hanging hand is all that is left: {one:?}"
    );
    assert_eq!(one.highest_tip, None);
}
