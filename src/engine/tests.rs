//! Windowing logic against tiny deterministic classifiers (the real bundle is in tests/engine_*.rs).

use super::*;
use crate::recognisers::RecogniserError;

const LEN: usize = 8;

/// Votes for the class whose index is the window's mean left-hand value (rounded); `None` when no hand.
struct MeanSeq;
impl SequenceClassifier for MeanSeq {
    fn layout(&self) -> Layout {
        Layout::Hands
    }
    fn window_len(&self) -> usize {
        LEN
    }
    fn num_classes(&self) -> usize {
        Gesture::COUNT
    }
    fn logits_into(&mut self, window: &[f32], out: &mut [f32]) -> Result<(), RecogniserError> {
        let f = Layout::Hands.len();
        if window.len() != LEN * f {
            return Err(RecogniserError::InputShape {
                expected: LEN * f,
                found: window.len(),
                what: "window",
            });
        }
        let rows: Vec<f32> = window
            .chunks_exact(f)
            .map(|r| r[0])
            .filter(|v| *v > 0.0)
            .collect();
        let c = if rows.is_empty() {
            Gesture::None.index()
        } else {
            (rows.iter().sum::<f32>() / rows.len() as f32).round() as usize
        };
        out.fill(0.0);
        out[c.min(Gesture::COUNT - 1)] = 8.0;
        Ok(())
    }
}

/// A frame classifier over the Hands layout whose logits (zeroed first) `fill` writes from the frame.
struct FrameFn(fn(&[f32], &mut [f32]));
impl FrameClassifier for FrameFn {
    fn layout(&self) -> Layout {
        Layout::Hands
    }
    fn num_classes(&self) -> usize {
        Gesture::COUNT
    }
    fn logits_into(&mut self, frame: &[f32], out: &mut [f32]) -> Result<(), RecogniserError> {
        out.fill(0.0);
        (self.0)(frame, out);
        Ok(())
    }
}

/// Votes for the class whose index is the frame's left-hand value.
fn value_vote(frame: &[f32], out: &mut [f32]) {
    out[(frame[0].round() as usize).min(Gesture::COUNT - 1)] = 8.0;
}

fn config() -> Config {
    let mut c = Config::default();
    c.window.len = LEN;
    c.window.min_frames = 4;
    c.window.stride = 2;
    c.fusion.mlp_span = 4;
    c.fusion.mlp_min_usable = 2;
    // The windowing tests read the MLP's vote off the left hand alone; the mirror's own test is below.
    c.fusion.mlp_mirror = false;
    c
}

fn engine(c: Config) -> Engine {
    engine_with_mlp(c, Box::new(FrameFn(value_vote)))
}

fn engine_with_mlp(c: Config, mlp: Box<dyn FrameClassifier>) -> Engine {
    let models = Models {
        layout: Layout::Hands,
        window_len: LEN,
        sttr: Some(Box::new(MeanSeq)),
        mlp: Some(mlp),
        normaliser: None,
        temperatures: (1.0, 1.0),
    };
    Engine::from_models(models, c).unwrap()
}

fn showing(g: Gesture) -> Frame {
    let mut f = Frame::empty(Layout::Hands);
    f.set_part(Part::LeftHand, &[g.index() as f32 + 0.0001; 63]);
    f
}

#[test]
fn steps_follow_min_frames_and_stride() {
    let mut e = engine(config());
    let mut steps = Vec::new();
    for i in 0..12 {
        if let Some(d) = e.push(&showing(Gesture::Okay), i as f64 / 30.0).unwrap() {
            steps.push((i, d.frames.clone()));
        }
    }
    // min_frames 4 -> first step on the 4th frame, then every 2nd.
    let at: Vec<usize> = steps.iter().map(|s| s.0).collect();
    assert_eq!(at, [3, 5, 7, 9, 11]);
    assert_eq!(steps[0].1, 0..4);
    assert_eq!(steps[4].1, 4..12, "the window holds the last {LEN} frames");
    let s = e.stats();
    assert_eq!(
        (s.frames_accepted, s.decisions, s.sttr_runs, s.mlp_runs),
        (12, 5, 5, 12)
    );
}

#[test]
fn consistent_evidence_fires_once_and_reports_both_models() {
    // The ST-TR speaks from the first step (half the window real), so that the fire has both models.
    let mut c = config();
    c.gate.sttr_min_fill = 0.5;
    c.gate.sttr_min_real = 0.5;
    let mut e = engine(c);
    let decisions: Vec<Decision> = (0..40)
        .filter_map(|i| e.push(&showing(Gesture::Stop), i as f64 / 30.0).unwrap())
        .collect();
    let fired: Vec<&Decision> = decisions.iter().filter(|d| d.fired).collect();
    assert_eq!(fired.len(), 1);
    let d = fired[0];
    assert_eq!(d.gesture, Gesture::Stop);
    assert_eq!(d.sttr.0, Gesture::Stop);
    assert_eq!(d.mlp.0, Gesture::Stop);
    assert!(
        d.confidence > 0.5 && d.weights.0 > 0.0 && d.weights.1 > 0.0,
        "{d:?}"
    );
    assert!(decisions.last().unwrap().gesture == Gesture::Stop && !decisions.last().unwrap().fired);
}

#[test]
fn bad_input_is_counted_never_fatal() {
    let mut e = engine(config());
    e.push(&showing(Gesture::Okay), 0.0).unwrap();
    assert!(
        e.push(&showing(Gesture::Okay), 0.0).unwrap().is_none(),
        "same timestamp"
    );
    assert!(
        e.push(&showing(Gesture::Okay), -1.0).unwrap().is_none(),
        "earlier timestamp"
    );
    assert!(e.push(&showing(Gesture::Okay), f64::NAN).unwrap().is_none());
    let mut nan = Frame::empty(Layout::Hands);
    nan.set_part(Part::RightHand, &[f32::NAN; 63]);
    e.push(&nan, 0.1).unwrap();
    e.push(&Frame::empty(Layout::Hands), 0.2).unwrap();
    // A holistic frame is converted to the model's hands layout.
    let mut holistic = Frame::empty(Layout::Holistic);
    holistic.set_part(Part::LeftHand, &[3.0; 63]);
    holistic.set_part(Part::Pose, &[0.5; 99]);
    e.push(&holistic, 0.3).unwrap();
    let s = e.stats();
    assert_eq!(s.out_of_order, 2);
    assert_eq!(s.bad_timestamps, 1);
    assert_eq!(s.non_finite_parts, 1);
    assert_eq!(s.empty_frames, 2, "the NaN-only frame and the empty one");
    assert_eq!(s.frames_accepted, 4);
    assert_eq!(s.mlp_runs, 2);
}

#[test]
fn stall_gives_no_decision_and_gap_resets_the_window() {
    let mut e = engine(config());
    assert!(e.tick(10.0).is_none(), "nothing to stall before the first frame");
    for i in 0..10 {
        e.push(&showing(Gesture::Stop), i as f64 / 30.0).unwrap();
    }
    let last = 9.0 / 30.0;
    assert!(e.tick(last + 0.1).is_none());
    let d = e.tick(last + 0.6).unwrap();
    assert!(d.stalled && d.gesture == Gesture::None && !d.fired);
    assert!(e.tick(last + 0.7).is_some_and(|d| d.stalled));
    assert_eq!(e.stats().stalls, 1);
    // 0.6 s is under the 1 s reset gap: the window is kept and the next frame gives a live step.
    assert!(
        e.push(&showing(Gesture::Stop), last + 0.65).unwrap().is_none(),
        "between strides"
    );
    let d = e.push(&showing(Gesture::Stop), last + 0.68).unwrap();
    assert!(d.is_some_and(|d| !d.stalled && d.frames == (4..12)));
    // A long gap empties the window: no step until min_frames again.
    assert!(e.push(&showing(Gesture::Stop), last + 5.0).unwrap().is_none());
    assert_eq!(e.stats().gap_resets, 1);
}

#[test]
fn set_config_keeps_the_window_and_rejects_bad_configs() {
    let mut e = engine(config());
    for i in 0..8 {
        e.push(&showing(Gesture::Okay), i as f64 / 30.0).unwrap();
    }
    let mut c = config();
    c.window.stride = 1;
    c.fusion.mlp_span = 6;
    e.set_config(c).unwrap();
    // Full window kept: the very next frame is a step with the whole window behind it.
    let d = e.push(&showing(Gesture::Okay), 8.0 / 30.0).unwrap().unwrap();
    assert_eq!(d.frames, 1..9);
    let mut bad = config();
    bad.window.len = 60;
    let err = e.set_config(bad).unwrap_err();
    assert_eq!(err.key(), Some("window.len"));
    assert_eq!(e.config().window.stride, 1, "the old config stays");
    assert_eq!(e.stats().config_reloads, 1);
}

#[test]
fn classify_clip_scores_each_model_and_leaves_the_stream_alone() {
    let mut e = engine(config());
    let frames: Vec<Frame> = (0..LEN).map(|_| showing(Gesture::Level)).collect();
    let s = e.classify_clip(&frames).unwrap();
    for p in [&s.sttr, &s.mlp, &s.fused] {
        assert_eq!(p.len(), Gesture::COUNT);
        assert_eq!(crate::arbiter::top2(p.as_slice()).0, Gesture::Level.index());
    }
    assert_eq!(e.stats().frames_in, 0);
    assert!(matches!(e.classify_clip(&[]), Err(EngineError::EmptyClip)));
}

#[test]
fn replaying_a_trace_reproduces_the_live_decisions() {
    let mut live = engine(config());
    let frames: Vec<Frame> = (0..60)
        .map(|i| match i / 10 {
            1 | 2 => showing(Gesture::Stop),
            4 => Frame::empty(Layout::Hands),
            _ => showing(Gesture::Okay),
        })
        .collect();
    let decided: Vec<Decision> = frames
        .iter()
        .enumerate()
        .filter_map(|(i, f)| live.push(f, i as f64 / 30.0).unwrap())
        .collect();
    assert!(decided.iter().any(|d| d.fired));
    let mut e = engine(config());
    let trace = e.trace(&frames, 30.0).unwrap();
    assert_eq!((trace.frames(), trace.steps()), (60, decided.len()));
    let mut d = e.decider_for(&config()).unwrap();
    assert_eq!(trace.replay(&mut d, Gesture::COUNT), decided);
}

/// Logits peaked on one class.
fn logits(g: Gesture) -> Vec<f32> {
    let mut l = vec![0.0; Gesture::COUNT];
    l[g.index()] = 8.0;
    l
}

/// The gate as it was before it existed: every rule off.
fn ungated(mut c: Config) -> Config {
    c.gate.sttr_min_fill = 1e-6;
    c.gate.sttr_min_real = 1e-6;
    c.gate.dynamic_min_motion = 0.0;
    c.gate.dynamic_needs_sttr = false;
    c.gate.static_needs_mlp = false;
    c.gate.static_sttr_veto = 1.0;
    c
}

fn decider(c: &Config) -> Decider {
    Decider::new(
        c,
        &c.resolve().unwrap(),
        (1.0, 1.0),
        Gesture::COUNT,
        Gesture::COUNT,
    )
}

/// One step of a trace: the ST-TR's top class, the MLP's for the frame before it (`None`: no hand),
/// the frames the window holds, how many of them are real, and the window's motion.
type TraceStep = (Option<Gesture>, Option<Gesture>, usize, usize, f32);

/// The fires (step, class) of a trace through `decider`.
fn fires(d: &mut Decider, steps: &[TraceStep]) -> Vec<(usize, Gesture)> {
    let mut out = Vec::new();
    for (i, &(sttr, mlp, filled, real_frames, motion)) in steps.iter().enumerate() {
        let m = mlp.map(logits);
        d.push_mlp(m.as_deref());
        let s = sttr.map(logits);
        let dec = d.step(&StepInput {
            sttr_logits: s.as_deref(),
            sttr_coverage: real_frames as f32 / 60.0,
            filled,
            real_frames,
            motion,
            stillness: crate::arbiter::Stillness::default(),
            coverage: crate::keypoints::Coverage::default(),
            frames: 0..1,
            t: i as f64 / 30.0,
        });
        if dec.fired {
            out.push((i, dec.gesture));
        }
    }
    out
}

#[test]
fn the_sttr_has_no_say_until_the_window_holds_enough_real_frames() {
    // The bench video as the engine saw it: no hand, an ST-TR sure of RIGHT from the first step while
    // the window fills one real frame a step from 20 (window.min_frames) to 60, then stays full, the arm
    // moving (so that only the fill rule is under test).
    let steps: Vec<_> = (20..=90)
        .map(|n: usize| (Some(Gesture::Right), None, n.min(60), n.min(60), 0.5))
        .collect();
    let mut c = Config::default();
    // The shipped config's powers: a model alone speaks at full weight, however little of the window
    // holds a diver.
    c.fusion.confidence_power = 0.0;
    c.fusion.coverage_power = 0.0;
    let hold = c.resolve().unwrap().policy[Gesture::Right.index()].hold as usize;
    let before = fires(&mut decider(&ungated(c.clone())), &steps);
    assert_eq!(
        before.first(),
        Some(&(hold - 1, Gesture::Right)),
        "fired at {} real frames before",
        20 + hold - 1
    );
    let mut only_fill = ungated(c.clone());
    only_fill.gate.sttr_min_fill = c.gate.sttr_min_fill;
    only_fill.gate.sttr_min_real = c.gate.sttr_min_real;
    let after = fires(&mut decider(&only_fill), &steps);
    let need = (c.gate.sttr_min_fill * 60.0).ceil() as usize;
    // Muted until `need` real frames, then it must hold for its `hold` steps.
    assert_eq!(after, [(need - 20 + hold - 1, Gesture::Right)]);
    // Detection gaps inside a full window count as missing too: a window one real frame short of
    // `sttr_min_real` stays mute.
    let short = (c.gate.sttr_min_real * 60.0).ceil() as usize - 1;
    let gappy: Vec<_> = (0..40)
        .map(|_| (Some(Gesture::Right), None, 60, short, 0.5))
        .collect();
    assert!(!fires(&mut decider(&ungated(c.clone())), &gappy).is_empty());
    assert!(fires(&mut decider(&only_fill), &gappy).is_empty());
}

#[test]
fn a_gap_refills_the_window_before_the_sttr_speaks_again() {
    // LEN 8: the ST-TR speaks once the window holds 8 frames, 4 of them real.
    let mut e = engine(config());
    let sttr_at = |e: &mut Engine, f: &Frame, t: f64| e.push(f, t).unwrap().map(|d| d.sttr.0);
    let okay = showing(Gesture::Okay);
    let mut t = 0.0;
    let mut seen = Vec::new();
    for _ in 0..8 {
        t += 1.0 / 30.0;
        seen.extend(sttr_at(&mut e, &okay, t));
    }
    // Steps at 4, 6 and 8 frames: mute while the window fills, then speaking.
    assert_eq!(seen, [Gesture::None, Gesture::None, Gesture::Okay]);
    // The diver lost for 3 s (a reset) and found again: mute until the window has filled again.
    t += 3.0;
    let mut seen = Vec::new();
    for _ in 0..8 {
        seen.extend(sttr_at(&mut e, &okay, t));
        t += 1.0 / 30.0;
    }
    assert_eq!(e.stats().gap_resets, 1);
    assert_eq!(seen, [Gesture::None, Gesture::None, Gesture::Okay]);
    // Lost for 5 frames only (no reset): 3 real frames of 8, under half of the window, mute again.
    let empty = Frame::empty(Layout::Hands);
    for _ in 0..5 {
        sttr_at(&mut e, &empty, t);
        t += 1.0 / 30.0;
    }
    let d = e.push(&okay, t).unwrap().expect("a step");
    assert_eq!(d.sttr, (Gesture::None, 0.0), "{d:?}");
}

#[test]
fn a_dynamic_sign_needs_arm_motion_and_the_sttr() {
    let c = Config::default();
    // ST-TR sure of RIGHT on a full window, no hand, the body still: fired before, not now.
    let still: Vec<_> = (0..30)
        .map(|_| (Some(Gesture::Right), None, 60, 60, 0.02))
        .collect();
    assert!(!fires(&mut decider(&ungated(c.clone())), &still).is_empty());
    assert_eq!(fires(&mut decider(&c), &still), []);
    // The arm moving: fires as before.
    let moving: Vec<_> = still.iter().map(|s| (s.0, s.1, s.2, s.3, 0.4)).collect();
    assert_eq!(
        fires(&mut decider(&c), &moving),
        fires(&mut decider(&ungated(c.clone())), &moving)
    );
    assert_eq!(fires(&mut decider(&c), &moving).len(), 1);
    // The MLP alone naming a dynamic class, the ST-TR saying NONE: no dynamic command, however the arm
    // moves.
    let mlp_only: Vec<_> = (0..30)
        .map(|_| (Some(Gesture::None), Some(Gesture::You), 60, 60, 0.4))
        .collect();
    assert_eq!(fires(&mut decider(&c), &mlp_only), []);
}

#[test]
fn a_static_sign_needs_the_hand_shape_and_a_window_that_allows_it() {
    let mut c = Config::default();
    // Weights that let the MLP carry a static class against an ST-TR sure of NONE (the shipped ones).
    c.fusion.sttr_weight_static = 0.1;
    c.fusion.confidence_power = 0.0;
    c.fusion.coverage_power = 0.0;
    // Hands at rest: the MLP reads ME, the ST-TR is sure nothing is signed. Fired before, not now.
    let at_rest: Vec<_> = (0..30)
        .map(|_| (Some(Gesture::None), Some(Gesture::Me), 60, 60, 0.0))
        .collect();
    assert!(!fires(&mut decider(&ungated(c.clone())), &at_rest).is_empty());
    assert_eq!(fires(&mut decider(&c), &at_rest), []);
    // The ST-TR agreeing that a held sign is there: fires as before.
    let shown: Vec<_> = (0..30)
        .map(|_| (Some(Gesture::Me), Some(Gesture::Me), 60, 60, 0.0))
        .collect();
    // (Once the MLP has its say: before, the ST-TR alone fired it, two steps sooner.)
    let gated = fires(&mut decider(&c), &shown);
    assert_eq!(gated.len(), 1);
    assert_eq!(gated[0].1, Gesture::Me);
    // No hand: the ST-TR alone cannot give a static command.
    let no_hand: Vec<_> = (0..30).map(|_| (Some(Gesture::Me), None, 60, 60, 0.0)).collect();
    assert!(!fires(&mut decider(&ungated(c.clone())), &no_hand).is_empty());
    assert_eq!(fires(&mut decider(&c), &no_hand), []);
}

#[test]
fn stop_is_not_slower_while_the_window_fills() {
    // The ST-TR reading the filling window as RIGHT, the MLP seeing the STOP hand from the start: STOP
    // fires as early with the gate as without it, and is never held back once the window is full and
    // the ST-TR sure of NONE.
    let c = Config::default();
    let filling: Vec<_> = (20..=60)
        .map(|n| (Some(Gesture::Right), Some(Gesture::Stop), n, n, 0.0))
        .collect();
    let gated = fires(&mut decider(&c), &filling);
    let before = fires(&mut decider(&ungated(c.clone())), &filling);
    assert_eq!(gated.first().map(|f| f.1), Some(Gesture::Stop));
    assert!(
        before.first().is_none_or(|b| gated[0].0 <= b.0),
        "gated {gated:?}, before {before:?}"
    );
    let idle_window: Vec<_> = (0..10)
        .map(|_| (Some(Gesture::None), Some(Gesture::Stop), 60, 60, 0.0))
        .collect();
    assert_eq!(
        fires(&mut decider(&c), &idle_window),
        fires(&mut decider(&ungated(c.clone())), &idle_window)
    );
}

/// LEFT's logit is the left hand's wrist x, RIGHT's the right hand's (Hands layout, raw values).
fn wrist_x(frame: &[f32], out: &mut [f32]) {
    out[Gesture::Left.index()] = frame[0];
    out[Gesture::Right.index()] = frame[63];
}

/// The left hand alone, its wrist at x 0.2.
fn left_wrist_at_0_2() -> Frame {
    let mut f = Frame::empty(Layout::Hands);
    let mut hand = [0.5f32; 63];
    hand[0] = 0.2;
    f.set_part(Part::LeftHand, &hand);
    f
}

#[test]
fn the_mirror_look_comes_back_with_left_and_right_exchanged_and_is_averaged_in() {
    let f = left_wrist_at_0_2();
    let mut mlp = FrameFn(wrist_x);
    let mut features = vec![0.0; Layout::Hands.len()];
    let mut junk = 0;
    Engine::convert(Layout::Hands, None, &f, &mut features, &mut junk);
    let mut logits = vec![0.0; Gesture::COUNT];
    mlp.logits_into(&features, &mut logits).unwrap();
    assert_eq!(logits[Gesture::Left.index()], 0.2);
    let mut view = MirrorView::new(Layout::Hands, Layout::Hands.len(), Gesture::COUNT);
    view.blend(&mut mlp, Layout::Hands, None, &f, &mut logits)
        .unwrap();
    // In the mirror the hand is the right one at x 0.8: RIGHT's logit there, LEFT's once exchanged back.
    assert!((logits[Gesture::Left.index()] - 0.5).abs() < 1e-6, "{logits:?}");
    assert_eq!(logits[Gesture::Right.index()], 0.0);
    // Nothing allocates per frame: the view keeps its buffers, whatever the frame.
    let cap = view.features.capacity();
    view.blend(&mut mlp, Layout::Hands, None, &f, &mut logits)
        .unwrap();
    assert_eq!(view.features.capacity(), cap);
}

#[test]
fn the_engine_takes_the_mirror_look_only_when_configured() {
    let run = |mirror: bool| {
        let mut c = config();
        c.fusion.mlp_mirror = mirror;
        let mut e = engine_with_mlp(c, Box::new(FrameFn(wrist_x)));
        e.clip_logits(&[left_wrist_at_0_2()]).unwrap().mlp
    };
    assert_eq!(run(false)[Gesture::Left.index()], 0.2);
    assert!((run(true)[Gesture::Left.index()] - 0.5).abs() < 1e-6);
}

/// A holistic frame: the pose's right wrist at x 0.3 and its left at 0.7, and one hand found at the
/// right wrist but named left by the detector.
fn misnamed_hand() -> Frame {
    use crate::keypoints::layout::pose;
    let mut f = Frame::empty(Layout::Holistic);
    let mut body = [0.5f32; 33 * 3];
    for (i, x) in [
        (pose::LEFT_SHOULDER, 0.6),
        (pose::RIGHT_SHOULDER, 0.4),
        (pose::LEFT_WRIST, 0.7),
        (pose::RIGHT_WRIST, 0.3),
    ] {
        body[i * 3] = x;
    }
    f.set_part(Part::Pose, &body);
    let mut hand = [0.5f32; 63];
    hand[0] = 0.3;
    f.set_part(Part::LeftHand, &hand);
    f
}

#[test]
fn a_hand_named_for_the_wrong_side_is_read_on_the_side_the_pose_puts_it() {
    let run = |by_pose: bool| {
        let mut c = config();
        c.stream.hands_by_pose = by_pose;
        let mut e = engine_with_mlp(c, Box::new(FrameFn(wrist_x)));
        e.clip_logits(&[misnamed_hand()]).unwrap().mlp
    };
    let (named, placed) = (run(false), run(true));
    assert_eq!(
        (named[Gesture::Left.index()], named[Gesture::Right.index()]),
        (0.3, 0.0)
    );
    assert_eq!(
        (placed[Gesture::Left.index()], placed[Gesture::Right.index()]),
        (0.0, 0.3)
    );
    assert!(Config::default().stream.hands_by_pose, "built in");
}
