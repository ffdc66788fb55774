//! The decision policy: fused distributions in, debounced gestures out.
//!
//! A class becomes a *candidate* when it leads with at least its `enter` probability and its `margin` over
//! the runner-up; it *fires* after `hold` consecutive candidate steps and then stays *active* until its
//! probability drops below `exit` (hysteresis) or another gesture fires.
//!
//! STOP is level-triggered: a STOP candidate for its hold always fires, however recently it fired before,
//! and is reported on every step while held. Every other gesture fires once per *showing*: after it fires,
//! it may fire again only once it has been quiet (below `exit`, not active) for `refractory_s` since it
//! was last engaged, and then as soon as it holds, however its probability ramps up.

use crate::config::{ClassPolicy, Resolved};
use crate::gesture::Gesture;

use super::top2;

const NONE: usize = Gesture::None as usize;
const STOP: usize = Gesture::Stop as usize;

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
    table: [ClassPolicy; Gesture::COUNT],
    active: Option<usize>,
    /// (class, consecutive candidate steps).
    streak: Option<(usize, u32)>,
    /// Per class, while the showing it fired in goes on: the last step time it was engaged (active, or at
    /// or above its exit level). `None`: it may fire. Never set for STOP.
    showing: [Option<f64>; Gesture::COUNT],
}

impl Policy {
    pub fn new(resolved: &Resolved) -> Policy {
        Policy {
            table: resolved.policy,
            active: None,
            streak: None,
            showing: [None; Gesture::COUNT],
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

    pub fn step(&mut self, p: &[f32; Gesture::COUNT], t: f64) -> Step {
        let (best, p1, p2) = top2(p);
        if let Some(a) = self.active
            && p[a] < self.table[a].exit
        {
            self.active = None;
        }
        // A showing ends once the class has gone `refractory_s` without an engaged step. This step's own
        // level is looked at only below, so that a class rising through [exit, enter) starts a new
        // showing rather than prolonging the old one.
        for (c, (showing, rule)) in self.showing.iter_mut().zip(&self.table).enumerate() {
            if let Some(last) = *showing
                && self.active != Some(c)
                && t - last >= rule.refractory_s
            {
                *showing = None;
            }
        }
        let candidate = (best != NONE && p1 >= self.table[best].enter && p1 - p2 >= self.table[best].margin)
            .then_some(best)
            .filter(|&c| Some(c) != self.active);
        let mut fired = false;
        match candidate {
            None => self.streak = None,
            Some(c) => {
                let count = match self.streak {
                    Some((s, n)) if s == c => n.saturating_add(1),
                    _ => 1,
                };
                self.streak = Some((c, count));
                // Checked on every step of the run: a run may fire as soon as the old showing ends.
                if count >= self.table[c].hold && self.showing[c].is_none() {
                    self.active = Some(c);
                    self.streak = None;
                    fired = true;
                }
            }
        }
        // The showing a gesture fires in starts with the fire; STOP's never holds it back.
        if let Some(a) = self.active.filter(|&a| fired && a != STOP) {
            self.showing[a] = Some(t);
        }
        let active = self.active;
        for (c, ((showing, rule), &pc)) in self.showing.iter_mut().zip(&self.table).zip(p).enumerate() {
            if let Some(last) = showing
                && (active == Some(c) || pc >= rule.exit)
            {
                *last = t;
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
}

#[cfg(test)]
mod tests;
