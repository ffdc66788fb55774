//! Command-line values for the library's named choices (model kind, ST-TR preset, optimiser, schedule).
//!
//! The library has no clap (it is embedded in programs with their own argument parsing), so its enums
//! only say their names; this turns those names into clap's possible values.

use clap::builder::{PossibleValuesParser, TypedValueParser};
use diverlink::recognisers::{ModelKind, SttrPreset};
use diverlink::train::{OptimiserKind, Schedule};

/// A library enum with a fixed set of values, each with the name it has in files and on the command line.
pub trait Named: Copy + Send + Sync + 'static {
    fn all() -> &'static [Self];
    fn name(self) -> &'static str;
}

macro_rules! named {
    ($($t:ty),*) => {$(
        impl Named for $t {
            fn all() -> &'static [Self] {
                &<$t>::ALL
            }
            fn name(self) -> &'static str {
                <$t>::name(self)
            }
        }
    )*};
}

named!(ModelKind, SttrPreset, OptimiserKind, Schedule);

/// `--flag NAME` for a [`Named`] enum: the names listed in `--help`, anything else refused by clap.
pub fn named<T: Named>() -> impl TypedValueParser<Value = T> {
    PossibleValuesParser::new(T::all().iter().map(|v| v.name())).try_map(|s: String| {
        T::all()
            .iter()
            .copied()
            .find(|v| v.name() == s)
            .ok_or_else(|| format!("unknown value '{s}'"))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every value is reachable by its name, so a name added to the library is on the command line too.
    #[test]
    fn every_name_parses_back_to_its_value() {
        fn check<T: Named + PartialEq + std::fmt::Debug>() {
            let cmd = clap::Command::new("t");
            for v in T::all() {
                let got = named::<T>().parse_ref(&cmd, None, std::ffi::OsStr::new(v.name()));
                assert_eq!(got.ok(), Some(*v));
            }
            assert!(
                named::<T>()
                    .parse_ref(&cmd, None, std::ffi::OsStr::new("nope"))
                    .is_err()
            );
        }
        check::<ModelKind>();
        check::<SttrPreset>();
        check::<OptimiserKind>();
        check::<Schedule>();
    }
}
