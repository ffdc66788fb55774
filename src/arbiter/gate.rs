//! Joint rejection: the evidence a gesture other than STOP needs from the two recognisers together,
//! besides its fused probability (docs/arbiter.md, "Joint rejection").
//!
//! - A **dynamic** gesture needs the ST-TR to rank it first (the window shows that movement) and the
//!   window to show the wrists moving against the body (`engine::motion`): a person standing still
//!   cannot sign RIGHT, however the camera moves. A sign with a held form (`gate.held_dynamic`:
//!   BUDDY_UP's index fingers pressed together) may stand still when the MLP names it too.
//! - A **static** gesture needs the MLP to rank it first with at least `static_min_mlp` (the hand shape
//!   is there, in enough recent frames: the log-linear pool would let a sure ST-TR carry a class the
//!   MLP barely supports) and the ST-TR not to be sure that the window holds no held sign (`None` and
//!   the dynamic classes together above `static_sttr_veto`).
//! - Every gesture but STOP needs a body that keeps facing the camera, and a static one a hand held
//!   still (`arbiter::held`: the turn and hold rules).
//! - **STOP** is exempt from everything but `gate.stop_tip_max_below` (both hands seen and down at the
//!   hips: no hand is raised) and `gate.stop_max_hold_motion` (off by default): it keeps the fast,
//!   level-triggered path of the policy, so that nothing here can make the safety command harder to
//!   give than `config::check_chain` proves it is; a raised hand is never held back by the first, and
//!   with the second set, a STOP is held back only while the raised hand moves (a wave), never while it
//!   is held still.
//!
//! A gesture that fails is *held back*: its fused probability is set to 0 before the policy sees the
//! distribution, so it can neither become a candidate nor keep an active gesture engaged, and no other
//! class gains from it (nothing is renormalised, so STOP's lead over its runner-up can only grow).

use crate::config::{GateConfig, Resolved};
use crate::gesture::{Gesture, Kind};

use super::held::{Stillness, failed_rule};
use super::top2;

const NONE: usize = Gesture::None as usize;
const STOP: usize = Gesture::Stop as usize;

/// What the two recognisers showed at one step, besides the fused distribution.
#[derive(Debug, Clone, Copy)]
pub struct Joint<'a> {
    /// The ST-TR's calibrated distribution, when it had its say this step.
    pub sttr: Option<&'a [f32; Gesture::COUNT]>,
    /// The MLP's pooled distribution, when it had its say this step.
    pub mlp: Option<&'a [f32; Gesture::COUNT]>,
    /// Body-centred wrist motion over the window (body lengths).
    pub motion: f32,
    /// Whether the raised hand is held and the body faces the camera (`engine::hold`).
    pub stillness: Stillness,
}

/// The joint rule with its config and class kinds resolved.
#[derive(Debug, Clone)]
pub struct Gate {
    cfg: GateConfig,
    kinds: [Kind; Gesture::COUNT],
    held_dynamic: [bool; Gesture::COUNT],
}

/// Index of the largest gesture entry (`None` left out): the class a recogniser names.
fn named(p: &[f32; Gesture::COUNT], include_none: bool) -> usize {
    if include_none {
        top2(p).0
    } else {
        top2(&p[..NONE]).0
    }
}

impl Gate {
    pub fn new(cfg: &GateConfig, resolved: &Resolved) -> Gate {
        Gate {
            cfg: cfg.clone(),
            kinds: resolved.kinds,
            held_dynamic: resolved.held_dynamic,
        }
    }

    /// Whether class `c` has the joint evidence it needs (always true for `None`).
    pub fn allows(&self, c: usize, j: &Joint) -> bool {
        self.refusal(c, j).is_none()
    }

    /// The rule class `c` fails (`sttr`, `motion`, `mlp`, `veto`, `turn`, `hold`, `place`, `shape`), if
    /// any.
    pub fn refusal(&self, c: usize, j: &Joint) -> Option<&'static str> {
        if c == NONE {
            return None;
        }
        if let Some(rule) = failed_rule(&self.cfg, self.kinds[c], Gesture::ALL[c], &j.stillness) {
            return Some(rule);
        }
        if c == STOP {
            return None;
        }
        // The hand shape: the MLP has had its say and names `c`.
        let mlp_names = j.mlp.is_some_and(|m| named(m, true) == c);
        match self.kinds[c] {
            Kind::Dynamic => {
                let sttr_names = j.sttr.is_some_and(|s| named(s, true) == c);
                if self.cfg.dynamic_needs_sttr && !sttr_names {
                    Some("sttr")
                } else if j.motion < self.cfg.dynamic_min_motion && !(self.held_dynamic[c] && mlp_names) {
                    Some("motion")
                } else {
                    None
                }
            }
            Kind::Static => {
                let against = j.sttr.map_or(0.0, |s| {
                    s.iter()
                        .enumerate()
                        .filter(|&(k, _)| k == NONE || self.kinds[k] == Kind::Dynamic)
                        .map(|(_, v)| v)
                        .sum::<f32>()
                });
                let mlp_weak = j.mlp.is_some_and(|m| m[c] < self.cfg.static_min_mlp);
                if (self.cfg.static_needs_mlp && !mlp_names) || mlp_weak {
                    Some("mlp")
                } else if against > self.cfg.static_sttr_veto && self.cfg.static_sttr_veto < 1.0 {
                    Some("veto")
                } else {
                    None
                }
            }
        }
    }

    /// Hold back every class of `fused` without its joint evidence (module docs): its probability is set
    /// to 0. Nothing is renormalised, so no other class gains from it, and the lead of STOP (never held
    /// back) over its runner-up can only grow. Returns the fused top gesture when it was held back, for
    /// the decision's report, with the rule it failed.
    pub fn apply(&self, j: &Joint, fused: &mut [f32; Gesture::COUNT]) -> Option<(Gesture, &'static str)> {
        let before = named(fused, false);
        let mut held = None;
        for (c, q) in fused.iter_mut().enumerate().take(NONE) {
            if let Some(rule) = self.refusal(c, j) {
                if c == before && *q > 0.0 {
                    held = Some((Gesture::ALL[c], rule));
                }
                *q = 0.0;
            }
        }
        held
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    fn peaked(c: Gesture, p: f32) -> [f32; Gesture::COUNT] {
        let mut v = [(1.0 - p) / (Gesture::COUNT - 1) as f32; Gesture::COUNT];
        v[c.index()] = p;
        v
    }

    fn gate() -> Gate {
        let c = Config::default();
        Gate::new(&c.gate, &c.resolve().unwrap())
    }

    #[test]
    fn a_dynamic_sign_needs_the_sttr_and_arm_motion() {
        let g = gate();
        let right = Gesture::Right.index();
        let s = peaked(Gesture::Right, 0.98);
        // The case the bench video showed: ST-TR sure of RIGHT, no hand for the MLP, the body still.
        let still = Joint {
            sttr: Some(&s),
            mlp: None,
            motion: 0.01,
            stillness: Stillness::default(),
        };
        assert!(!g.allows(right, &still));
        let mut q = s;
        assert_eq!(g.apply(&still, &mut q), Some((Gesture::Right, "motion")));
        assert_eq!(q[right], 0.0);
        assert!(q.iter().all(|v| *v < 0.01), "{q:?}");
        // The same with the arm moving fires as before.
        let moving = Joint { motion: 0.4, ..still };
        assert!(g.allows(right, &moving));
        let mut q = s;
        assert_eq!(g.apply(&moving, &mut q), None);
        // RIGHT keeps its probability; the classes nobody showed evidence for lose theirs to NONE.
        assert_eq!(q[right], s[right]);
        assert_eq!(q[Gesture::Left.index()], 0.0);
        // Motion without the ST-TR naming the sign: the MLP alone cannot give a dynamic command.
        let m = peaked(Gesture::Right, 0.9);
        let other = peaked(Gesture::You, 0.6);
        for sttr in [None, Some(&other)] {
            let j = Joint {
                sttr,
                mlp: Some(&m),
                motion: 0.4,
                stillness: Stillness::default(),
            };
            assert!(!g.allows(right, &j), "{sttr:?}");
        }
    }

    #[test]
    fn a_held_buddy_up_passes_the_moving_arm_rule_only_with_both_recognisers_naming_it() {
        let mut c = Config::default();
        c.gate.held_dynamic = vec!["BUDDY_UP".into()];
        let g = Gate::new(&c.gate, &c.resolve().unwrap());
        let buddy = Gesture::BuddyUp.index();
        let s = peaked(Gesture::BuddyUp, 0.9);
        let m = peaked(Gesture::BuddyUp, 0.6);
        // Index fingers pressed together and held: the arms still, both recognisers name it.
        let pressed = Joint {
            sttr: Some(&s),
            mlp: Some(&m),
            motion: 0.05,
            stillness: Stillness::default(),
        };
        assert_eq!(g.refusal(buddy, &pressed), None);
        // Without the MLP's say (no hand) or with another hand shape, the still arms hold it back.
        let other = peaked(Gesture::Okay, 0.6);
        for mlp in [None, Some(&other)] {
            assert_eq!(
                g.refusal(buddy, &Joint { mlp, ..pressed }),
                Some("motion"),
                "{mlp:?}"
            );
        }
        // The ST-TR's first rank is still needed.
        let you = peaked(Gesture::You, 0.6);
        assert_eq!(
            g.refusal(
                buddy,
                &Joint {
                    sttr: Some(&you),
                    ..pressed
                }
            ),
            Some("sttr")
        );
        // A dynamic sign not on the list keeps the rule, whatever the MLP says.
        let right = Gesture::Right.index();
        let (sr, mr) = (peaked(Gesture::Right, 0.9), peaked(Gesture::Right, 0.6));
        let still_right = Joint {
            sttr: Some(&sr),
            mlp: Some(&mr),
            ..pressed
        };
        assert_eq!(g.refusal(right, &still_right), Some("motion"));
        // Off (an empty list): BUDDY_UP needs the moving arm like every dynamic sign.
        c.gate.held_dynamic.clear();
        let off = Gate::new(&c.gate, &c.resolve().unwrap());
        assert_eq!(off.refusal(buddy, &pressed), Some("motion"));
    }

    #[test]
    fn a_static_sign_needs_the_hand_shape_and_a_window_that_does_not_rule_it_out() {
        let g = gate();
        let me = Gesture::Me.index();
        let shape = peaked(Gesture::Me, 0.7);
        let agree = peaked(Gesture::Me, 0.6);
        let ok = Joint {
            sttr: Some(&agree),
            mlp: Some(&shape),
            motion: 0.0,
            stillness: Stillness::default(),
        };
        assert!(g.allows(me, &ok));
        // No hand (the MLP silent) or another hand shape: held back.
        assert!(!g.allows(me, &Joint { mlp: None, ..ok }));
        let level = peaked(Gesture::Level, 0.7);
        assert!(!g.allows(
            me,
            &Joint {
                mlp: Some(&level),
                ..ok
            }
        ));
        // Hands at rest: the ST-TR sure that nothing is signed.
        let idle = peaked(Gesture::None, 0.97);
        assert!(!g.allows(
            me,
            &Joint {
                sttr: Some(&idle),
                ..ok
            }
        ));
        // An ST-TR that has not spoken yet (window still filling) does not veto.
        assert!(g.allows(me, &Joint { sttr: None, ..ok }));
    }

    #[test]
    fn a_static_sign_needs_more_than_a_weak_first_rank_from_the_mlp() {
        let mut c = Config::default();
        c.gate.static_min_mlp = 0.3;
        let g = Gate::new(&c.gate, &c.resolve().unwrap());
        let me = Gesture::Me.index();
        // A hand resting at the belly: the ST-TR sure of ME, the MLP ranking ME first with a quarter of
        // its mass (the log-linear pool alone would let the ST-TR carry it).
        let sure = peaked(Gesture::Me, 0.99);
        let weak = peaked(Gesture::Me, 0.25);
        let j = Joint {
            sttr: Some(&sure),
            mlp: Some(&weak),
            motion: 0.0,
            stillness: Stillness::default(),
        };
        assert_eq!(g.refusal(me, &j), Some("mlp"));
        let shape = peaked(Gesture::Me, 0.35);
        assert_eq!(
            g.refusal(
                me,
                &Joint {
                    mlp: Some(&shape),
                    ..j
                }
            ),
            None
        );
        // STOP keeps its fast path.
        let stop = peaked(Gesture::Stop, 0.25);
        assert_eq!(
            g.refusal(
                Gesture::Stop.index(),
                &Joint {
                    mlp: Some(&stop),
                    ..j
                }
            ),
            None
        );
    }

    #[test]
    fn a_waving_hand_or_a_turning_body_holds_a_static_sign_back_but_not_stop() {
        let g = gate();
        let me = Gesture::Me.index();
        let shape = peaked(Gesture::Me, 0.7);
        let held = Joint {
            sttr: None,
            mlp: Some(&shape),
            motion: 0.0,
            stillness: Stillness {
                hand_motion: Some(0.02),
                turn: 1.1,
                ..Stillness::default()
            },
        };
        assert_eq!(g.refusal(me, &held), None);
        let waving = Joint {
            stillness: Stillness {
                hand_motion: Some(0.5),
                ..held.stillness
            },
            ..held
        };
        let mut q = shape;
        assert_eq!(g.apply(&waving, &mut q), Some((Gesture::Me, "hold")));
        let turning = Joint {
            stillness: Stillness {
                turn: 8.0,
                ..held.stillness
            },
            ..held
        };
        assert_eq!(g.refusal(me, &turning), Some("turn"));
        // STOP with its built-in config: never held back, however the hand moves or the body turns.
        let stop = Gesture::Stop.index();
        for j in [held, waving, turning] {
            assert_eq!(g.refusal(stop, &j), None);
        }
    }

    #[test]
    fn stop_is_held_back_only_with_both_hands_at_the_hips() {
        let g = gate();
        let stop = Gesture::Stop.index();
        let at = |highest_tip: Option<f32>| Joint {
            sttr: None,
            mlp: None,
            motion: 0.0,
            stillness: Stillness {
                highest_tip,
                ..Stillness::default()
            },
        };
        // Both hands hanging (the highest fingertip well below the hips): STOP is held back, and the
        // decision says so. A hand up at the chest, or not both hands seen: it passes.
        let mut q = peaked(Gesture::Stop, 0.8);
        assert_eq!(g.apply(&at(Some(1.7)), &mut q), Some((Gesture::Stop, "place")));
        assert_eq!(q[stop], 0.0);
        for tip in [Some(0.6), None] {
            assert_eq!(g.refusal(stop, &at(tip)), None, "{tip:?}");
        }
    }

    #[test]
    fn stop_is_never_held_back_by_the_recognisers() {
        let g = gate();
        let idle = peaked(Gesture::None, 0.999);
        let j = Joint {
            sttr: Some(&idle),
            mlp: None,
            motion: 0.0,
            stillness: Stillness::default(),
        };
        assert!(g.allows(Gesture::Stop.index(), &j));
        let mut q = peaked(Gesture::Stop, 0.8);
        let before = q;
        assert_eq!(g.apply(&j, &mut q), None);
        assert_eq!(q[Gesture::Stop.index()], before[Gesture::Stop.index()]);
    }

    #[test]
    fn the_rules_can_be_turned_off() {
        let mut c = Config::default();
        c.gate.dynamic_min_motion = 0.0;
        c.gate.dynamic_needs_sttr = false;
        c.gate.static_needs_mlp = false;
        c.gate.static_sttr_veto = 1.0;
        c.gate.static_min_mlp = 0.0;
        c.gate.max_turn = 0.0;
        c.gate.static_max_hold_motion = 0.0;
        c.gate.stop_max_hold_motion = 0.0;
        c.gate.stop_tip_max_below = 0.0;
        let g = Gate::new(&c.gate, &c.resolve().unwrap());
        let idle = peaked(Gesture::None, 0.999);
        let j = Joint {
            sttr: Some(&idle),
            mlp: None,
            motion: 0.0,
            // Both hands at the hips: only STOP's place rule would hold anything back.
            stillness: Stillness {
                highest_tip: Some(1.7),
                ..Stillness::default()
            },
        };
        for c in Gesture::SDG11 {
            assert!(g.allows(c.index(), &j), "{c}");
        }
    }
}
