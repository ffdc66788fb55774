//! The SDG11 gesture vocabulary: eleven diver hand signals plus `None`.
//!
//! It lives in the mission crate because the mission consumes gestures and must be embeddable without
//! any ML code; the `diverlink` crate re-exports it as `diverlink::gesture`.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// One of the eleven SDG11 classes, or `None` (no gesture / idle).
///
/// The discriminant order is the class index used by every model bundle: the eleven SDG11 classes in the
/// order of the authors' class list, then `None` last so that 11-class models can ignore it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "SCREAMING_SNAKE_CASE")]
pub enum Gesture {
    Ascend,
    Descend,
    Me,
    Stop,
    Right,
    BuddyUp,
    FollowMe,
    Okay,
    Left,
    You,
    Level,
    None,
}

/// Whether a gesture is recognisable from one frame (a held hand shape) or needs motion over time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Kind {
    Static,
    Dynamic,
}

impl fmt::Display for Kind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Kind::Static => "static",
            Kind::Dynamic => "dynamic",
        })
    }
}

impl Gesture {
    /// The eleven SDG11 classes in class-index order (without `None`).
    pub const SDG11: [Gesture; 11] = [
        Gesture::Ascend,
        Gesture::Descend,
        Gesture::Me,
        Gesture::Stop,
        Gesture::Right,
        Gesture::BuddyUp,
        Gesture::FollowMe,
        Gesture::Okay,
        Gesture::Left,
        Gesture::You,
        Gesture::Level,
    ];

    /// The number of classes: the eleven SDG11 gestures and `None`. Every probability vector over
    /// gestures (fusion, the policy, the metrics) has this length.
    pub const COUNT: usize = 12;

    /// All twelve classes in class-index order, `None` last.
    pub const ALL: [Gesture; Self::COUNT] = [
        Gesture::Ascend,
        Gesture::Descend,
        Gesture::Me,
        Gesture::Stop,
        Gesture::Right,
        Gesture::BuddyUp,
        Gesture::FollowMe,
        Gesture::Okay,
        Gesture::Left,
        Gesture::You,
        Gesture::Level,
        Gesture::None,
    ];

    /// Class index (position in [`Gesture::ALL`]).
    pub fn index(self) -> usize {
        self as usize
    }

    /// The gesture at class index `i`, if any.
    pub fn from_index(i: usize) -> Option<Gesture> {
        Self::ALL.get(i).copied()
    }

    /// Canonical upper-case name, as the authors spell their folders (`BUDDY_UP`, `NONE`).
    pub fn name(self) -> &'static str {
        match self {
            Gesture::Ascend => "ASCEND",
            Gesture::Descend => "DESCEND",
            Gesture::Me => "ME",
            Gesture::Stop => "STOP",
            Gesture::Right => "RIGHT",
            Gesture::BuddyUp => "BUDDY_UP",
            Gesture::FollowMe => "FOLLOW_ME",
            Gesture::Okay => "OKAY",
            Gesture::Left => "LEFT",
            Gesture::You => "YOU",
            Gesture::Level => "LEVEL",
            Gesture::None => "NONE",
        }
    }

    /// The paper's default kind: held hand shapes are static, movements are dynamic.
    /// `None` is treated as static (it is judged frame by frame).
    pub fn default_kind(self) -> Kind {
        match self {
            Gesture::Ascend
            | Gesture::Descend
            | Gesture::Okay
            | Gesture::Stop
            | Gesture::Level
            | Gesture::Me
            | Gesture::None => Kind::Static,
            Gesture::BuddyUp | Gesture::FollowMe | Gesture::Left | Gesture::Right | Gesture::You => {
                Kind::Dynamic
            }
        }
    }

    /// Resolve a name as found in folder names, CSV labels or config keys.
    ///
    /// Case, spaces, hyphens and underscores are ignored, and the older extractor's names resolve too
    /// (`ToRight`, `ToLeft`, `OK`, `STAY`, `BUDDYUP`, `FOLLOW ME`).
    pub fn parse_name(name: &str) -> Option<Gesture> {
        let key: String = name
            .chars()
            .filter(|c| !matches!(c, ' ' | '_' | '-'))
            .flat_map(char::to_uppercase)
            .collect();
        Some(match key.as_str() {
            "ASCEND" | "UP" => Gesture::Ascend,
            "DESCEND" | "DOWN" => Gesture::Descend,
            "ME" => Gesture::Me,
            "STOP" | "STAY" => Gesture::Stop,
            "RIGHT" | "TORIGHT" => Gesture::Right,
            "BUDDYUP" => Gesture::BuddyUp,
            "FOLLOWME" => Gesture::FollowMe,
            "OKAY" | "OK" => Gesture::Okay,
            "LEFT" | "TOLEFT" => Gesture::Left,
            "YOU" => Gesture::You,
            "LEVEL" => Gesture::Level,
            "NONE" | "IDLE" => Gesture::None,
            _ => return None,
        })
    }

    /// Human-readable list of the accepted canonical names, for error messages.
    pub fn known_names() -> String {
        Self::ALL.iter().map(|g| g.name()).collect::<Vec<_>>().join(", ")
    }
}

impl fmt::Display for Gesture {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A name that is not a gesture; the message lists the known names.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown gesture name {name:?}; known names: {known} (aliases: ToRight, ToLeft, OK, STAY, BUDDYUP, \"FOLLOW ME\")", known = Gesture::known_names())]
pub struct UnknownGesture {
    pub name: String,
}

impl FromStr for Gesture {
    type Err = UnknownGesture;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Gesture::parse_name(s).ok_or_else(|| UnknownGesture { name: s.to_string() })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indices_round_trip() {
        for (i, g) in Gesture::ALL.iter().enumerate() {
            assert_eq!(g.index(), i);
            assert_eq!(Gesture::from_index(i), Some(*g));
        }
        assert_eq!(Gesture::from_index(12), None);
    }

    #[test]
    fn aliases_resolve() {
        assert_eq!("ToRight".parse::<Gesture>().unwrap(), Gesture::Right);
        assert_eq!("ToLeft".parse::<Gesture>().unwrap(), Gesture::Left);
        assert_eq!("OK".parse::<Gesture>().unwrap(), Gesture::Okay);
        assert_eq!("STAY".parse::<Gesture>().unwrap(), Gesture::Stop);
        assert_eq!("BUDDYUP".parse::<Gesture>().unwrap(), Gesture::BuddyUp);
        assert_eq!("FOLLOW ME".parse::<Gesture>().unwrap(), Gesture::FollowMe);
        assert_eq!("follow_me".parse::<Gesture>().unwrap(), Gesture::FollowMe);
        for g in Gesture::ALL {
            assert_eq!(g.name().parse::<Gesture>().unwrap(), g);
        }
    }

    #[test]
    fn unknown_name_lists_known_names() {
        let err = "WAVE".parse::<Gesture>().unwrap_err().to_string();
        assert!(
            err.contains("WAVE") && err.contains("BUDDY_UP") && err.contains("LEVEL"),
            "{err}"
        );
    }

    #[test]
    fn kinds_follow_the_paper() {
        let dynamic: Vec<_> = Gesture::SDG11
            .iter()
            .filter(|g| g.default_kind() == Kind::Dynamic)
            .collect();
        assert_eq!(
            dynamic,
            [
                &Gesture::Right,
                &Gesture::BuddyUp,
                &Gesture::FollowMe,
                &Gesture::Left,
                &Gesture::You
            ]
        );
    }
}
