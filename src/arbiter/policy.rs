//! The decision policy: fused distributions in, debounced gestures out.
//!
//! A class becomes a *candidate* when it leads with at least its `enter` probability and its `margin` over
//! the runner-up; it *fires* after `hold` consecutive candidate steps and then stays *active* until its
//! probability drops below `exit` (hysteresis) or another gesture fires. A gesture may fire again only
//! after it has been quiet (below `exit`, not active) for `refractory_s`: one command per gesture shown.

use crate::config::{ClassPolicy, Resolved};
use crate::gesture::Gesture;

use super::{CLASSES, top2};

const NONE: usize = Gesture::None as usize;

/// The policy's verdict for one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    /// The active gesture, or `Gesture::None`.
    pub gesture: Gesture,
    /// True on the step the gesture fired.
    pub fired: bool,
    /// The fused probability of `gesture` (for `None`: one minus the top gesture's probability).
    pub confidence: f32,
}

#[derive(Debug, Clone)]
pub struct Policy {
    table: [ClassPolicy; CLASSES],
    active: Option<usize>,
    /// (class, consecutive candidate steps, whether the class was quiet long enough when the run began).
    streak: Option<(usize, u32, bool)>,
    /// Last time each class was engaged (active, or at/above its exit level after having fired).
    last_engaged: [Option<f64>; CLASSES],
}

impl Policy {
    pub fn new(resolved: &Resolved) -> Policy {
        Policy {
            table: resolved.policy,
            active: None,
            streak: None,
            last_engaged: [None; CLASSES],
        }
    }

    /// New thresholds; the active gesture and refractory clocks carry over.
    pub fn set_table(&mut self, resolved: &Resolved) {
        self.table = resolved.policy;
    }

    /// The active gesture, if any.
    pub fn active(&self) -> Option<Gesture> {
        self.active.and_then(Gesture::from_index)
    }

    /// Drop the active gesture and any run in progress (stalled stream, reset window). Refractory clocks
    /// keep running so that a gesture cannot fire twice across a dropout.
    pub fn release(&mut self) {
        self.active = None;
        self.streak = None;
    }

    pub fn step(&mut self, p: &[f32; CLASSES], t: f64) -> Step {
        let (best, p1, p2) = top2(p);
        if let Some(a) = self.active
            && p[a] < self.table[a].exit
        {
            self.active = None;
        }
        let candidate = (best != NONE && p1 >= self.table[best].enter && p1 - p2 >= self.table[best].margin)
            .then_some(best)
            .filter(|&c| Some(c) != self.active);
        let mut fired = false;
        match candidate {
            None => self.streak = None,
            Some(c) => {
                let (count, quiet) = match self.streak {
                    Some((s, n, q)) if s == c => (n + 1, q),
                    _ => (1, self.quiet_enough(c, t)),
                };
                self.streak = Some((c, count, quiet));
                if count >= self.table[c].hold && quiet {
                    self.active = Some(c);
                    self.streak = None;
                    fired = true;
                }
            }
        }
        // Refractory clocks see this step only after the candidate check above, so a run's own first
        // step does not count as the class being busy.
        let active = self.active;
        for (c, ((last, rule), &pc)) in self
            .last_engaged
            .iter_mut()
            .zip(&self.table)
            .zip(p)
            .enumerate()
            .take(NONE)
        {
            if active == Some(c) || (last.is_some() && pc >= rule.exit) {
                *last = Some(t);
            }
        }
        match self.active {
            Some(a) => Step {
                gesture: Gesture::ALL[a],
                fired,
                confidence: p[a],
            },
            None => {
                let top_gesture = p[..NONE].iter().copied().fold(0.0, f32::max);
                Step {
                    gesture: Gesture::None,
                    fired: false,
                    confidence: 1.0 - top_gesture,
                }
            }
        }
    }

    fn quiet_enough(&self, c: usize, t: f64) -> bool {
        self.last_engaged[c].is_none_or(|last| t - last >= self.table[c].refractory_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    fn peaked(c: Gesture, p: f32) -> [f32; CLASSES] {
        let mut v = [(1.0 - p) / (CLASSES - 1) as f32; CLASSES];
        v[c.index()] = p;
        v
    }

    fn policy() -> Policy {
        Policy::new(&Config::default().resolve().unwrap())
    }

    /// Feed `steps` of `p` at 30 steps a second from `t0`; return the times it fired.
    fn feed(pol: &mut Policy, p: &[f32; CLASSES], t0: f64, steps: usize) -> Vec<(f64, Gesture)> {
        (0..steps)
            .filter_map(|i| {
                let t = t0 + i as f64 / 30.0;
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
        assert!((fired[0].0 - (hold - 1) as f64 / 30.0).abs() < 1e-9);
        assert_eq!(pol.active(), Some(Gesture::Okay));
    }

    #[test]
    fn weak_or_close_evidence_is_none() {
        let mut pol = policy();
        assert!(feed(&mut pol, &peaked(Gesture::Okay, 0.5), 0.0, 60).is_empty());
        let mut close = peaked(Gesture::Okay, 0.62);
        close[Gesture::Level.index()] = 0.45;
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
        feed(&mut pol, &peaked(Gesture::Okay, 0.45), 1.0, 10);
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
        let stop_hold = Config::default().resolve().unwrap().policy[Gesture::Stop.index()].hold;
        assert!(stop_hold < Config::default().policy.default.hold);
        feed(&mut pol, &peaked(Gesture::Okay, 0.9), 0.0, 30);
        let fired = feed(&mut pol, &peaked(Gesture::Stop, 0.55), 1.0, 30);
        assert_eq!(fired.len(), 1);
        assert_eq!(fired[0].1, Gesture::Stop);
        assert!((fired[0].0 - (1.0 + (stop_hold - 1) as f64 / 30.0)).abs() < 1e-9);
        assert_eq!(pol.active(), Some(Gesture::Stop));
    }
}
