//! The hold, turn, place and shape rules of the joint rejection (docs/arbiter.md, "Joint rejection",
//! rules 5 to 8): a sign is given facing the buddy, a static sign is a hand held still, STOP is a
//! raised hand and ME is an open hand at the chest.
//!
//! - **Turn**: every gesture but STOP is held back while the body turns over the window (the ratio of
//!   its shoulder width to its torso length, as the camera sees it, changes by more than
//!   `gate.max_turn`): a diver turning side-on and prone is swimming, whatever her arms do.
//! - **Hold**: a static gesture is held back while the raised hand moves (its hold motion over the last
//!   third of a second above `gate.static_max_hold_motion`; STOP: above `gate.stop_max_hold_motion`):
//!   waving, rocking a hand and handling gear move it, a held sign does not.
//!
//! - **Place**: ME is held back while the raised hand's index fingertip is up at the face (more than
//!   `gate.me_tip_max_above` above the shoulder line) or down at the hips (more than
//!   `gate.me_tip_max_below` below it): ME is given at the chest.
//!   STOP is held back while both hands are down at the hips (neither index fingertip came higher than
//!   `gate.stop_tip_max_below` below the shoulder line over the last third of a second): STOP is a
//!   raised hand; hands that hang, rest or swim are not.
//!
//! - **Shape**: ME is held back while the raised hand's index finger is curled (its reach from the
//!   wrist below `gate.me_min_index_reach` knuckle distances): ME points at the chest, or lays the flat
//!   hand or the fingertips on it; a fist at the chest is "low on air".
//!
//! Missing evidence never holds a gesture back: no hand measured (too few frames with a hand) passes
//! the hold, place and shape rules (STOP's place rule needs both hands measured), no pose passes the
//! turn rule. The measures are `engine::hold`'s.

use crate::config::GateConfig;
use crate::gesture::{Gesture, Kind};

/// What the two rules read at one step (`engine::hold::Held`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stillness {
    /// Hold motion of the raised hand, body lengths; `None` without a hand in enough recent frames.
    pub hand_motion: Option<f32>,
    /// The window's turn (a ratio, at least 1).
    pub turn: f32,
    /// Where the raised hand's index fingertip is (median over the last third of a second), body
    /// lengths from the shoulder midpoint, y down; `None` without a hand in enough recent frames.
    pub tip: Option<[f32; 2]>,
    /// How far the raised hand's index fingertip reaches from the wrist, in knuckle distances (about
    /// 1.9 straight, under 1 in a fist; median over the last third of a second); `None` without a hand
    /// in enough recent frames.
    pub index_reach: Option<f32>,
    /// The highest either hand's index fingertip came over the last third of a second, body lengths
    /// below the shoulder line; `None` unless both hands were detected in enough recent frames (with
    /// one, the other may be the signing hand, unseen).
    pub highest_tip: Option<f32>,
}

impl Default for Stillness {
    fn default() -> Self {
        Stillness {
            hand_motion: None,
            turn: 1.0,
            tip: None,
            index_reach: None,
            highest_tip: None,
        }
    }
}

/// Which of the rules holds `gesture` (of kind `kind`) back.
pub fn failed_rule(cfg: &GateConfig, kind: Kind, gesture: Gesture, s: &Stillness) -> Option<&'static str> {
    let stop = gesture == Gesture::Stop;
    if !stop && cfg.max_turn > 0.0 && s.turn > cfg.max_turn {
        return Some("turn");
    }
    // ME points at (or lays an open hand on) one's own chest: a hand up at the face is at the mask, the
    // nose or the regulator, one down at the hips rests or swims, a fist at the chest is "low on air".
    // `tip[1]` is body lengths below the shoulder line.
    if gesture == Gesture::Me {
        if let Some([_, below]) = s.tip {
            let above_limit = cfg.me_tip_max_above > 0.0 && -below > cfg.me_tip_max_above;
            let below_limit = cfg.me_tip_max_below > 0.0 && below > cfg.me_tip_max_below;
            if above_limit || below_limit {
                return Some("place");
            }
        }
        if cfg.me_min_index_reach > 0.0 && s.index_reach.is_some_and(|r| r < cfg.me_min_index_reach) {
            return Some("shape");
        }
    }
    // STOP is a raised hand: both hands down at the hips hang, rest or swim.
    if stop && cfg.stop_tip_max_below > 0.0 && s.highest_tip.is_some_and(|b| b > cfg.stop_tip_max_below) {
        return Some("place");
    }
    let limit = if stop {
        cfg.stop_max_hold_motion
    } else if kind == Kind::Static {
        cfg.static_max_hold_motion
    } else {
        0.0
    };
    match s.hand_motion {
        Some(m) if limit > 0.0 && m > limit => Some("hold"),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    fn cfg() -> GateConfig {
        Config::default().gate
    }

    const HELD: Stillness = Stillness {
        hand_motion: Some(0.03),
        turn: 1.1,
        tip: None,
        index_reach: None,
        highest_tip: None,
    };
    const WAVING: Stillness = Stillness {
        hand_motion: Some(0.4),
        ..HELD
    };
    const SWIMMING: Stillness = Stillness {
        hand_motion: Some(0.05),
        turn: 6.0,
        ..HELD
    };

    #[test]
    fn a_held_shape_passes_and_a_moving_one_is_held_back() {
        let c = cfg();
        assert_eq!(failed_rule(&c, Kind::Static, Gesture::Okay, &HELD), None);
        assert_eq!(
            failed_rule(&c, Kind::Static, Gesture::Okay, &WAVING),
            Some("hold")
        );
        // A dynamic sign moves the hand by definition: the hold rule is for static signs only.
        assert_eq!(failed_rule(&c, Kind::Dynamic, Gesture::Okay, &WAVING), None);
        // No hand measured is no evidence of movement.
        let unseen = Stillness {
            hand_motion: None,
            ..WAVING
        };
        assert_eq!(failed_rule(&c, Kind::Static, Gesture::Okay, &unseen), None);
    }

    #[test]
    fn me_is_given_at_the_chest() {
        let c = cfg();
        let at = |below: f32| Stillness {
            tip: Some([0.1, below]),
            ..HELD
        };
        // At the chest, and unmeasured: passes. At the face or down at the hips: held back.
        for below in [0.6, 0.0, 1.0] {
            assert_eq!(
                failed_rule(&c, Kind::Static, Gesture::Me, &at(below)),
                None,
                "{below}"
            );
        }
        assert_eq!(failed_rule(&c, Kind::Static, Gesture::Me, &HELD), None);
        for below in [-0.5, 1.4] {
            assert_eq!(
                failed_rule(&c, Kind::Static, Gesture::Me, &at(below)),
                Some("place"),
                "{below}"
            );
        }
        // Only ME: other signs are given anywhere.
        assert_eq!(failed_rule(&c, Kind::Static, Gesture::Okay, &at(-0.5)), None);
        assert_eq!(failed_rule(&c, Kind::Static, Gesture::Stop, &at(1.4)), None);
        // Off when both limits are 0.
        let off = GateConfig {
            me_tip_max_above: 0.0,
            me_tip_max_below: 0.0,
            ..c.clone()
        };
        assert_eq!(failed_rule(&off, Kind::Static, Gesture::Me, &at(-0.5)), None);
    }

    #[test]
    fn me_needs_an_open_index_finger() {
        let c = GateConfig {
            me_min_index_reach: 1.2,
            ..cfg()
        };
        let shaped = |reach: Option<f32>| Stillness {
            index_reach: reach,
            ..HELD
        };
        // Pointing, a flat hand, bunched fingertips, and no hand measured: pass. A fist: held back.
        for reach in [Some(1.9), Some(1.6), Some(1.25), None] {
            assert_eq!(
                failed_rule(&c, Kind::Static, Gesture::Me, &shaped(reach)),
                None,
                "{reach:?}"
            );
        }
        assert_eq!(
            failed_rule(&c, Kind::Static, Gesture::Me, &shaped(Some(0.8))),
            Some("shape")
        );
        // Only ME: ASCEND's and STOP's fists are their signs.
        for g in [Gesture::Ascend, Gesture::Stop] {
            assert_eq!(failed_rule(&c, Kind::Static, g, &shaped(Some(0.8))), None, "{g}");
        }
        let off = GateConfig {
            me_min_index_reach: 0.0,
            ..c.clone()
        };
        assert_eq!(
            failed_rule(&off, Kind::Static, Gesture::Me, &shaped(Some(0.3))),
            None
        );
    }

    #[test]
    fn a_turning_body_holds_back_every_sign_but_stop() {
        let c = cfg();
        for kind in [Kind::Static, Kind::Dynamic] {
            assert_eq!(failed_rule(&c, kind, Gesture::Okay, &SWIMMING), Some("turn"));
        }
        assert_eq!(failed_rule(&c, Kind::Static, Gesture::Stop, &SWIMMING), None);
    }

    #[test]
    fn stop_fires_when_held_and_is_held_back_only_by_its_own_opt_in_limit() {
        let mut c = cfg();
        // Built in: STOP is exempt, held or waved.
        assert_eq!(c.stop_max_hold_motion, 0.0);
        for s in [HELD, WAVING, SWIMMING] {
            assert_eq!(failed_rule(&c, Kind::Static, Gesture::Stop, &s), None, "{s:?}");
        }
        // With the limit set, a STOP held still still passes; only a moving hand is held back.
        c.stop_max_hold_motion = 0.25;
        assert_eq!(failed_rule(&c, Kind::Static, Gesture::Stop, &HELD), None);
        assert_eq!(failed_rule(&c, Kind::Static, Gesture::Stop, &SWIMMING), None);
        assert_eq!(
            failed_rule(&c, Kind::Static, Gesture::Stop, &WAVING),
            Some("hold")
        );
    }

    #[test]
    fn stop_is_a_raised_hand() {
        let c = GateConfig {
            stop_tip_max_below: 1.5,
            ..cfg()
        };
        let at = |below: f32| Stillness {
            highest_tip: Some(below),
            ..HELD
        };
        let stop = |c: &GateConfig, s: &Stillness| failed_rule(c, Kind::Static, Gesture::Stop, s);
        // A hand up at the face, at the shoulder, at the belly: STOP. Both hanging at the hips: held back.
        for below in [-0.4, 0.0, 0.9] {
            assert_eq!(stop(&c, &at(below)), None, "{below}");
        }
        assert_eq!(stop(&c, &at(1.7)), Some("place"));
        // Not both hands measured (the other may be the signing hand, lost for a few frames) is no
        // evidence, whatever the one hand seen does; and 0 turns the rule off.
        let one = Stillness {
            tip: Some([0.2, 1.7]),
            ..HELD
        };
        assert_eq!(stop(&c, &one), None);
        let off = GateConfig {
            stop_tip_max_below: 0.0,
            ..c.clone()
        };
        assert_eq!(stop(&off, &at(1.7)), None);
        // The limit is STOP's: a static sign other than ME is given wherever the diver holds it.
        assert_eq!(failed_rule(&c, Kind::Static, Gesture::Okay, &at(1.7)), None);
    }

    #[test]
    fn zero_turns_each_rule_off() {
        let mut c = cfg();
        c.max_turn = 0.0;
        c.static_max_hold_motion = 0.0;
        for s in [WAVING, SWIMMING] {
            assert_eq!(failed_rule(&c, Kind::Static, Gesture::Okay, &s), None, "{s:?}");
            assert_eq!(failed_rule(&c, Kind::Dynamic, Gesture::Okay, &s), None, "{s:?}");
        }
    }
}
