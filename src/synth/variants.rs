//! The ways divers perform each sign: named forms (thumb or flat hand, ring or closed "O", still or
//! moving, ...) and the per-performance modifiers (which hand, how many repetitions, size, tempo, reach).
//!
//! Forms come from diving-training material (docs/synthetic-divers.md lists them with their sources).
//! Each form belongs to one performance family, `a` or `b`, so that a model can be trained on the forms
//! of one family and tested on forms it never saw. The `classic` family is the generator's original
//! performance of every sign, kept byte for byte.

use rand::Rng;
use serde::Serialize;

use super::families::PerformanceFamily;
use crate::gesture::Gesture;

/// One named way of performing a sign. LEFT and RIGHT share their forms (`Turn*`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(into = "&'static str")]
pub enum Form {
    OkayRing,
    OkayClosed,
    OkayPushed,
    OkayHead,
    AscendStill,
    AscendRising,
    DescendStill,
    DescendSinking,
    StopPalm,
    StopFist,
    LevelDrift,
    LevelSweep,
    BuddyPump,
    BuddyVertical,
    BuddyTap,
    BuddyPressed,
    TurnFlatSweep,
    TurnPointSweep,
    TurnIndex,
    TurnThumb,
    TurnArmSweep,
    YouPush,
    YouExtended,
    YouClose,
    MePoint,
    MeFingertips,
    MeFlat,
    MeTap,
    FollowPointBack,
    FollowSequence,
    FollowBeckon,
    FollowSweep,
}

impl From<Form> for &'static str {
    fn from(f: Form) -> &'static str {
        f.name()
    }
}

use Form::*;

const OKAY: [Form; 4] = [OkayRing, OkayHead, OkayClosed, OkayPushed];
const ASCEND: [Form; 2] = [AscendStill, AscendRising];
const DESCEND: [Form; 2] = [DescendStill, DescendSinking];
const STOP: [Form; 2] = [StopPalm, StopFist];
const LEVEL: [Form; 2] = [LevelDrift, LevelSweep];
const BUDDY: [Form; 4] = [BuddyPump, BuddyVertical, BuddyTap, BuddyPressed];
const TURN: [Form; 5] = [TurnFlatSweep, TurnPointSweep, TurnIndex, TurnThumb, TurnArmSweep];
const YOU: [Form; 3] = [YouPush, YouExtended, YouClose];
const ME: [Form; 4] = [MePoint, MeFingertips, MeFlat, MeTap];
const FOLLOW: [Form; 4] = [FollowPointBack, FollowSequence, FollowBeckon, FollowSweep];

impl Form {
    /// Every form of a sign, family `a` first (`NONE` has none).
    pub fn of(g: Gesture) -> &'static [Form] {
        match g {
            Gesture::Okay => &OKAY,
            Gesture::Ascend => &ASCEND,
            Gesture::Descend => &DESCEND,
            Gesture::Stop => &STOP,
            Gesture::Level => &LEVEL,
            Gesture::BuddyUp => &BUDDY,
            Gesture::Left | Gesture::Right => &TURN,
            Gesture::You => &YOU,
            Gesture::Me => &ME,
            Gesture::FollowMe => &FOLLOW,
            Gesture::None => &[],
        }
    }

    /// The forms of `g` in one performance family (the classic family's are the original forms).
    pub fn in_family(g: Gesture, family: PerformanceFamily) -> Vec<Form> {
        Form::of(g)
            .iter()
            .copied()
            .filter(|f| match family {
                PerformanceFamily::Classic => f.is_classic(),
                fam => f.family() == fam,
            })
            .collect()
    }

    /// Name within its sign (`thumb`, `closed-o`); [`Form::id`] adds the sign.
    pub fn name(self) -> &'static str {
        match self {
            OkayRing => "ring",
            OkayClosed => "closed-o",
            OkayPushed => "pushed",
            OkayHead => "head",
            AscendStill | DescendStill => "still",
            AscendRising => "rising",
            DescendSinking => "sinking",
            StopPalm => "palm",
            StopFist => "fist",
            LevelDrift => "drift",
            LevelSweep => "sweep",
            BuddyPump => "pump",
            BuddyVertical => "vertical",
            BuddyTap | MeTap => "tap",
            BuddyPressed => "pressed",
            TurnFlatSweep => "flat-sweep",
            TurnPointSweep => "point-sweep",
            TurnIndex => "index",
            TurnThumb => "thumb",
            TurnArmSweep => "arm-sweep",
            YouPush => "push",
            YouExtended => "extended",
            YouClose => "close",
            MePoint => "point",
            MeFingertips => "fingertips",
            MeFlat => "flat",
            FollowPointBack => "point-back",
            FollowSequence => "sequence",
            FollowBeckon => "beckon",
            FollowSweep => "forward-sweep",
        }
    }

    /// `SIGN:form`, e.g. `LEFT:thumb`.
    pub fn id(self, g: Gesture) -> String {
        format!("{}:{}", g.name(), self.name())
    }

    /// The performance family the form belongs to (`a` or `b`).
    pub fn family(self) -> PerformanceFamily {
        match self {
            OkayRing | OkayHead | AscendStill | DescendStill | StopPalm | LevelDrift | BuddyPump
            | BuddyVertical | TurnFlatSweep | TurnPointSweep | TurnIndex | YouPush | YouExtended
            | MePoint | MeFingertips | FollowPointBack | FollowSequence => PerformanceFamily::A,
            _ => PerformanceFamily::B,
        }
    }

    /// One of the forms the generator had before families existed (all in family `a`).
    pub fn is_classic(self) -> bool {
        matches!(
            self,
            OkayRing
                | AscendStill
                | DescendStill
                | StopPalm
                | LevelDrift
                | BuddyPump
                | BuddyVertical
                | TurnFlatSweep
                | TurnPointSweep
                | YouPush
                | MePoint
                | FollowPointBack
        )
    }

    /// Length of one cycle of the form's repeated movement, in motion time (seconds at tempo 1 and
    /// period factor 1); `None` for a form that is held still.
    pub fn cycle(self) -> Option<f64> {
        Some(match self {
            OkayPushed => 1.2,
            AscendRising | DescendSinking => 0.9,
            LevelSweep => 2.2,
            BuddyPump | BuddyVertical => 0.6,
            BuddyTap => 0.45,
            TurnFlatSweep | TurnPointSweep => 1.0,
            TurnIndex => 0.7,
            TurnThumb => 0.9,
            TurnArmSweep => 1.3,
            YouPush => 0.8,
            YouExtended | YouClose => 0.6,
            MeTap => 0.5,
            FollowPointBack => 1.1,
            FollowSequence => 2.4,
            FollowBeckon => 0.8,
            FollowSweep => 1.4,
            _ => return None,
        })
    }
}

/// How one sign is performed: its form and the modifiers drawn for this performance.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Performance {
    pub form: Form,
    /// Signs with the other arm than the usual one (the off hand; for LEFT / RIGHT the arm on the
    /// other side, which then points across the body). BUDDY_UP always uses both.
    pub other_hand: bool,
    /// Cycles of the repeated movement before the hand holds still (`None`: until the sign ends).
    pub reps: Option<u32>,
    /// Factors on the diver's tempo, movement size and reach (arm extended or close to the body).
    pub speed: f64,
    pub amp: f64,
    pub reach: f64,
}

/// `lo..hi`, or its mirror image about 1 (`1/hi..1/lo`), with even odds: a factor well away from 1
/// on either side.
fn off_centre(rng: &mut impl Rng, lo: f64, hi: f64) -> f64 {
    let x = rng.random_range(lo..hi);
    if rng.random_bool(0.5) { x } else { 1.0 / x }
}

impl Performance {
    /// Draw a performance of `g` in `family`; `None` for the classic family (the original generator,
    /// whose forms and modifiers live in [`super::gestures::Style`]) and for `NONE`.
    pub fn sample(family: PerformanceFamily, g: Gesture, rng: &mut impl Rng) -> Option<Performance> {
        if family == PerformanceFamily::Classic {
            return None;
        }
        let forms = Form::in_family(g, family);
        let form = *forms.get(rng.random_range(0..forms.len().max(1)))?;
        let dynamic = form.cycle().is_some();
        let p = match family {
            // Modifiers near the diver's habits.
            PerformanceFamily::A => Performance {
                form,
                other_hand: rng.random_bool(0.2),
                reps: (dynamic && rng.random_bool(0.4)).then(|| rng.random_range(2..=4)),
                speed: rng.random_range(0.9..1.1),
                amp: rng.random_range(0.9..1.1),
                reach: rng.random_range(0.92..1.08),
            },
            // Modifiers outside family a's ranges: slower or faster, smaller or bigger, closer or
            // further out, more often the other hand, fewer repetitions.
            _ => Performance {
                form,
                other_hand: rng.random_bool(0.35),
                reps: (dynamic && rng.random_bool(0.6)).then(|| rng.random_range(1..=2)),
                speed: off_centre(rng, 1.22, 1.5),
                amp: off_centre(rng, 1.2, 1.4),
                reach: off_centre(rng, 1.12, 1.25),
            },
        };
        Some(p)
    }

    /// Motion time after the last repetition is frozen, so the hand holds the cycle's starting pose.
    pub fn motion_time(&self, m: f64) -> f64 {
        match (self.reps, self.form.cycle()) {
            (Some(n), Some(c)) => m.min(n as f64 * c),
            _ => m,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_sign_has_forms_in_both_families_and_one_classic() {
        for g in Gesture::SDG11 {
            for fam in [
                PerformanceFamily::A,
                PerformanceFamily::B,
                PerformanceFamily::Classic,
            ] {
                assert!(!Form::in_family(g, fam).is_empty(), "{g:?} has no {fam:?} form");
            }
            for f in Form::of(g) {
                assert!(!f.is_classic() || f.family() == PerformanceFamily::A, "{f:?}");
            }
        }
    }

    #[test]
    fn form_names_are_unique_within_a_sign() {
        for g in Gesture::SDG11 {
            let mut names: Vec<&str> = Form::of(g).iter().map(|f| f.name()).collect();
            names.sort_unstable();
            let n = names.len();
            names.dedup();
            assert_eq!(names.len(), n, "{g:?}");
        }
    }
}
