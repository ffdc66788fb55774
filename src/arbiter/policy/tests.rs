//! The policy's rules on hand-made traces, and its safety properties over random probability traces.

use proptest::prelude::*;

use super::*;
use crate::config::{Config, Resolved};

const DT: f64 = 1.0 / 30.0;
const STOP: usize = Gesture::Stop as usize;

fn peaked(c: Gesture, p: f32) -> [f32; Gesture::COUNT] {
    let mut v = [(1.0 - p) / (Gesture::COUNT - 1) as f32; Gesture::COUNT];
    v[c.index()] = p;
    v
}

fn resolved() -> Resolved {
    Config::default().resolve().unwrap()
}

fn policy() -> Policy {
    Policy::new(&resolved())
}

/// Feed `steps` of `p` at 30 steps a second from `t0`; return the times it fired.
fn feed(pol: &mut Policy, p: &[f32; Gesture::COUNT], t0: f64, steps: usize) -> Vec<(f64, Gesture)> {
    (0..steps)
        .filter_map(|i| {
            let t = t0 + i as f64 * DT;
            let s = pol.step(p, t);
            s.fired.then_some((t, s.gesture))
        })
        .collect()
}

#[test]
fn fires_once_after_hold_and_stays_active() {
    let mut pol = policy();
    let hold = Config::default().policy.default.hold as usize;
    let fired = feed(&mut pol, &peaked(Gesture::Okay, 0.9), 0.0, 60);
    assert_eq!(fired.len(), 1);
    assert!((fired[0].0 - (hold - 1) as f64 * DT).abs() < 1e-9);
    assert_eq!(pol.active(), Some(Gesture::Okay));
}

#[test]
fn weak_or_close_evidence_is_none() {
    let mut pol = policy();
    assert!(feed(&mut pol, &peaked(Gesture::Okay, 0.5), 0.0, 60).is_empty());
    let mut close = peaked(Gesture::Okay, 0.62);
    close[Gesture::Level.index()] = 0.62 - Config::default().policy.default.margin / 2.0;
    assert!(feed(&mut pol, &close, 2.0, 60).is_empty());
    assert!(feed(&mut pol, &peaked(Gesture::None, 0.95), 4.0, 60).is_empty());
    let s = pol.step(&peaked(Gesture::None, 0.95), 6.0);
    assert_eq!(s.gesture, Gesture::None);
    assert!(s.confidence > 0.9);
}

#[test]
fn hysteresis_and_refractory() {
    let mut pol = policy();
    assert_eq!(feed(&mut pol, &peaked(Gesture::Okay, 0.9), 0.0, 30).len(), 1);
    // A dip between exit and enter keeps it active.
    let d = Config::default().policy.default;
    feed(
        &mut pol,
        &peaked(Gesture::Okay, (d.exit + d.enter) / 2.0),
        1.0,
        10,
    );
    assert_eq!(pol.active(), Some(Gesture::Okay));
    // Dropping below exit releases; coming straight back does not fire twice.
    feed(&mut pol, &peaked(Gesture::None, 0.9), 1.5, 5);
    assert_eq!(pol.active(), None);
    assert!(feed(&mut pol, &peaked(Gesture::Okay, 0.9), 1.7, 30).is_empty());
    // After a quiet refractory period, it fires again.
    feed(&mut pol, &peaked(Gesture::None, 0.9), 2.7, 90);
    assert_eq!(feed(&mut pol, &peaked(Gesture::Okay, 0.9), 5.8, 30).len(), 1);
}

#[test]
fn stop_is_faster_and_switching_fires_the_new_gesture() {
    let mut pol = policy();
    let stop = resolved().policy[STOP];
    let stop_hold = stop.hold;
    // Never more steps, and a lower bar, than any other gesture.
    assert!(stop_hold <= Config::default().policy.default.hold);
    assert!(stop.enter < Config::default().policy.default.enter);
    feed(&mut pol, &peaked(Gesture::Okay, 0.9), 0.0, 30);
    let fired = feed(&mut pol, &peaked(Gesture::Stop, 0.55), 1.0, 30);
    assert_eq!(fired.len(), 1);
    assert_eq!(fired[0].1, Gesture::Stop);
    assert!((fired[0].0 - (1.0 + (stop_hold - 1) as f64 * DT)).abs() < 1e-9);
    assert_eq!(pol.active(), Some(Gesture::Stop));
}

/// Fire `g`, let 5 s of NONE pass, then show `g` rising through `ramp` (one step each) to 0.9 held for
/// 10 s: the fires of that second showing.
fn second_showing(g: Gesture, ramp: &[f32]) -> Vec<(f64, Gesture)> {
    let mut pol = policy();
    assert_eq!(feed(&mut pol, &peaked(g, 0.9), 0.0, 30).len(), 1);
    feed(&mut pol, &peaked(Gesture::None, 0.9), 1.0, 150);
    let mut t = 6.0;
    let mut fired = Vec::new();
    for &p in ramp {
        fired.extend(feed(&mut pol, &peaked(g, p), t, 1));
        t += DT;
    }
    fired.extend(feed(&mut pol, &peaked(g, 0.9), t, 300));
    fired
}

#[test]
fn a_second_stop_rising_gradually_fires() {
    // The trace: the ramp passes through [exit, enter) before STOP leads; it used to refresh the
    // refractory clock at every step, so the run never counted as quiet and STOP was never heard.
    let fired = second_showing(Gesture::Stop, &[0.2, 0.4, 0.6]);
    assert_eq!(fired.len(), 1, "{fired:?}");
    assert_eq!(fired[0].1, Gesture::Stop);
    // An abrupt rise fires too (it always did).
    assert_eq!(second_showing(Gesture::Stop, &[0.2]).len(), 1);
}

#[test]
fn a_second_gesture_rising_gradually_fires_once() {
    let fired = second_showing(Gesture::Ascend, &[0.2, 0.3, 0.4, 0.5, 0.55, 0.62, 0.7]);
    assert_eq!(fired.len(), 1, "{fired:?}");
    assert_eq!(fired[0].1, Gesture::Ascend);
}

#[test]
fn stop_fires_again_at_once_with_no_refractory() {
    let mut pol = policy();
    let stop_hold = resolved().policy[STOP].hold as usize;
    assert_eq!(feed(&mut pol, &peaked(Gesture::Stop, 0.9), 0.0, 10).len(), 1);
    // Released for two steps, then held again: it fires after its hold, however recent the last fire.
    feed(&mut pol, &peaked(Gesture::None, 0.9), 10.0 * DT, 2);
    assert_eq!(pol.active(), None);
    let fired = feed(&mut pol, &peaked(Gesture::Stop, 0.9), 12.0 * DT, 10);
    assert_eq!(fired.len(), 1, "{fired:?}");
    assert!((fired[0].0 - (12 + stop_hold - 1) as f64 * DT).abs() < 1e-9);
    // While held it is reported on every step, so that the mission's level-triggered STOP keeps hearing it.
    for i in 0..30 {
        let s = pol.step(&peaked(Gesture::Stop, 0.9), 1.0 + i as f64 * DT);
        assert_eq!((s.gesture, s.fired), (Gesture::Stop, false));
        assert!((s.confidence - 0.9).abs() < 1e-6);
    }
}

#[test]
fn a_gesture_held_without_a_quiet_gap_fires_once_across_a_switch() {
    // OKAY fires, LEVEL takes over while OKAY stays above its exit level, OKAY leads again: the same
    // showing, so no second OKAY. Levels set here: with an enter above 0.52 plus its exit (the shipped
    // engine.toml's 0.8 and 0.48) no distribution has both.
    let mut cfg = Config::default();
    (cfg.policy.default.enter, cfg.policy.default.exit) = (0.6, 0.36);
    let mut pol = Policy::new(&cfg.resolve().unwrap());
    assert_eq!(feed(&mut pol, &peaked(Gesture::Okay, 0.9), 0.0, 30).len(), 1);
    let mut both = peaked(Gesture::Level, 0.6);
    both[Gesture::Okay.index()] = 0.38;
    let hold = cfg.policy.default.hold as f64;
    assert_eq!(
        feed(&mut pol, &both, 1.0, 30),
        vec![(1.0 + (hold - 1.0) * DT, Gesture::Level)]
    );
    assert!(feed(&mut pol, &peaked(Gesture::Okay, 0.9), 2.0, 120).is_empty());
}

// ---- properties over random probability traces ----

/// One step's probabilities: `lead` at `level`, `runner` at `second` (at most what is left), the rest
/// shared evenly; the vector sums to 1.
fn vector(lead: usize, level: f32, runner: usize, second: f32) -> [f32; Gesture::COUNT] {
    let level = level.clamp(0.0, 1.0);
    let mut v = [0.0; Gesture::COUNT];
    v[lead] = level;
    let (others, left) = if runner == lead {
        (Gesture::COUNT - 1, 1.0 - level)
    } else {
        let s = second.clamp(0.0, 1.0 - level);
        v[runner] = s;
        (Gesture::COUNT - 2, 1.0 - level - s)
    };
    for (i, x) in v.iter_mut().enumerate() {
        if i != lead && i != runner {
            *x = left / others as f32;
        }
    }
    v
}

/// A stretch of steps: `class` moving linearly from `from` to `to` over `len` steps, with a runner-up.
#[derive(Debug, Clone)]
struct Segment {
    class: usize,
    from: f32,
    to: f32,
    runner: usize,
    second: f32,
    len: usize,
}

fn class() -> impl Strategy<Value = usize> {
    // STOP, OKAY and NONE often, so that traces revisit the same classes within their refractory times.
    prop_oneof![
        3 => Just(STOP),
        3 => Just(Gesture::Okay.index()),
        2 => Just(Gesture::None.index()),
        2 => 0..Gesture::COUNT,
    ]
}

fn segment() -> impl Strategy<Value = Segment> {
    (
        class(),
        0.0f32..1.0,
        0.0f32..1.0,
        class(),
        0.0f32..0.5,
        1usize..45,
    )
        .prop_map(|(class, from, to, runner, second, len)| Segment {
            class,
            from,
            to,
            runner,
            second,
            len,
        })
}

fn expand(segments: &[Segment]) -> Vec<[f32; Gesture::COUNT]> {
    let mut out = Vec::new();
    for s in segments {
        for i in 0..s.len {
            let f = if s.len == 1 {
                1.0
            } else {
                i as f32 / (s.len - 1) as f32
            };
            out.push(vector(s.class, s.from + (s.to - s.from) * f, s.runner, s.second));
        }
    }
    out
}

/// One threshold set for every class but STOP, and STOP's own (refractory at least 3 steps, so that a
/// quiet gap means at least two quiet steps).
fn table() -> impl Strategy<Value = Resolved> {
    let rule = (0.35f32..0.9, 0.1f32..0.95, 0.0f32..0.2, 1u32..10, 0.1f64..2.5).prop_map(
        |(enter, exit_share, margin, hold, refractory_s)| ClassPolicy {
            enter,
            exit: enter * exit_share,
            margin,
            hold,
            refractory_s,
        },
    );
    (rule.clone(), rule).prop_map(|(rest, stop)| {
        let mut r = resolved();
        r.policy = [rest; Gesture::COUNT];
        r.policy[STOP] = stop;
        r
    })
}

/// True when `c` would be a candidate at `p` (it leads with its enter level and margin).
fn leads(r: &Resolved, p: &[f32; Gesture::COUNT], c: usize) -> bool {
    let (best, p1, p2) = top2(p);
    best == c && p1 >= r.policy[c].enter && p1 - p2 >= r.policy[c].margin
}

fn run(r: &Resolved, trace: &[[f32; Gesture::COUNT]]) -> Vec<Step> {
    let mut pol = Policy::new(r);
    trace
        .iter()
        .enumerate()
        .map(|(i, p)| pol.step(p, i as f64 * DT))
        .collect()
}

/// `c` at `level` leading by at least `margin` (runner-up just under the margin).
fn leading(c: usize, level: f32, margin: f32, runner: usize) -> [f32; Gesture::COUNT] {
    let runner = if runner == c {
        (c + 1) % Gesture::COUNT
    } else {
        runner
    };
    vector(c, level, runner, level - margin - 0.02)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, failure_persistence: None, ..ProptestConfig::default() })]

    /// STOP held as a candidate for its hold is reported as STOP, whatever came before; and the step on
    /// which any gesture starts being reported is a fire.
    #[test]
    fn stop_held_for_its_hold_is_always_reported(
        r in table(),
        history in proptest::collection::vec(segment(), 1..12),
        level in 0.0f32..1.0,
        runner in 0..Gesture::COUNT,
    ) {
        let stop = r.policy[STOP];
        let hold = stop.hold as usize;
        let mut trace = expand(&history);
        let start = trace.len();
        let level = stop.enter + (1.0 - stop.enter) * level * 0.9;
        // A last run of exactly `hold` STOP-candidate steps.
        for _ in 0..hold {
            trace.push(leading(STOP, level, stop.margin, runner));
        }
        prop_assert!(leads(&r, &trace[start], STOP));
        let steps = run(&r, &trace);
        for (i, step) in steps.iter().enumerate().skip(hold - 1) {
            if (i + 1 - hold..=i).all(|j| leads(&r, &trace[j], STOP)) {
                prop_assert_eq!(step.gesture, Gesture::Stop, "step {} of {:?}", i, history);
            }
        }
        for i in 0..steps.len() {
            let before = if i == 0 { Gesture::None } else { steps[i - 1].gesture };
            if steps[i].gesture != Gesture::None && steps[i].gesture != before {
                prop_assert!(steps[i].fired, "step {} reports {} unfired", i, steps[i].gesture);
                // A fired decision carries at least its enter level (the mission's STOP gate relies on it).
                prop_assert!(steps[i].confidence >= r.policy[steps[i].gesture.index()].enter);
            }
        }
    }

    /// A gesture shown after a quiet refractory period, rising through any ramp to a candidate level and
    /// held for its hold, fires exactly once during that showing.
    #[test]
    fn a_gesture_shown_after_quiet_fires_exactly_once(
        r in table(),
        history in proptest::collection::vec(segment(), 0..10),
        c in (0..Gesture::COUNT - 1).prop_filter("not STOP", |&c| c != STOP),
        quiet_extra in 0usize..20,
        ramp in proptest::collection::vec((0.0f32..1.0, 0..Gesture::COUNT, 0.0f32..0.5), 0..40),
        held in (0usize..30, 0.0f32..1.0, 0..Gesture::COUNT),
        tail in proptest::collection::vec((0.0f32..1.0, 0..Gesture::COUNT, 0.0f32..0.5), 0..40),
    ) {
        let rule = r.policy[c];
        let mut trace = expand(&history);
        // Quiet: below exit (so not active either) for at least the refractory period.
        let quiet = (rule.refractory_s / DT).ceil() as usize + 1 + quiet_extra;
        let other = (c + 1) % (Gesture::COUNT - 1);
        for _ in 0..quiet {
            trace.push(vector(other, 0.5, c, rule.exit * 0.5));
        }
        let shown = trace.len();
        // The ramp: anything below enter; other classes may lead and even fire meanwhile.
        for &(f, runner, second) in &ramp {
            trace.push(vector(c, rule.enter * f * 0.999, runner, second));
        }
        let (extra, level, runner) = held;
        let level = rule.enter + (1.0 - rule.enter) * level * 0.9;
        for _ in 0..rule.hold as usize + extra {
            trace.push(leading(c, level, rule.margin, runner));
        }
        // The tail: still shown (at or above exit), whatever else happens.
        for &(f, runner, second) in &tail {
            trace.push(vector(c, rule.exit + (1.0 - rule.exit) * f, runner, second));
        }
        let steps = run(&r, &trace);
        let fires = steps[shown..]
            .iter()
            .filter(|s| s.fired && s.gesture.index() == c)
            .count();
        prop_assert_eq!(fires, 1, "class {} shown from step {}", Gesture::ALL[c], shown);
    }

    /// Two fires of one gesture other than STOP always have a quiet gap of at least its refractory time
    /// between them: two consecutive engaged steps (reported, or at or above exit) that far apart.
    #[test]
    fn no_gesture_fires_twice_without_a_quiet_gap(
        r in table(),
        history in proptest::collection::vec(segment(), 1..16),
    ) {
        let trace = expand(&history);
        let steps = run(&r, &trace);
        for c in (0..Gesture::COUNT - 1).filter(|&c| c != STOP) {
            let rule = r.policy[c];
            let engaged: Vec<usize> = (0..steps.len())
                .filter(|&i| steps[i].gesture.index() == c || trace[i][c] >= rule.exit)
                .collect();
            let fires: Vec<usize> = (0..steps.len())
                .filter(|&i| steps[i].fired && steps[i].gesture.index() == c)
                .collect();
            for w in fires.windows(2) {
                let gap = engaged
                    .windows(2)
                    .filter(|e| e[0] >= w[0] && e[1] <= w[1])
                    .any(|e| (e[1] - e[0]) as f64 * DT >= rule.refractory_s - 1e-9);
                prop_assert!(gap, "{} fired at steps {} and {} with no quiet gap", Gesture::ALL[c], w[0], w[1]);
            }
        }
    }
}
