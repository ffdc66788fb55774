//! The generator's variety split into named families along four axes, so that whole families can be
//! held out of training: how the signs are performed, where the camera is, how the detector fails, and
//! what the diver does between signals.
//!
//! A set is generated from a [`Families`] selection: every clip and recording draws one family per axis
//! from the selection (from a random stream of its own, so a one-family selection draws nothing and the
//! default selection generates exactly the original set). A selection is written as a spec string:
//! `perf=b/camera=near,above/noise=flicker,silt/activity=social,lookalike`, or a preset name
//! (`classic`, `train`, `holdout`, `all`), optionally followed by `/axis=...` overrides.

use std::fmt;

use rand::Rng;
use serde::Serialize;

use super::Degrade;
use super::activity::ActivityFamily;
use super::camera::ViewRanges;

/// Which performances of the signs (see [`super::variants::Form`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum PerformanceFamily {
    /// The generator's original performance of each sign (its forms are all in `a`).
    Classic,
    /// The classic forms and a few more, with modifiers near the diver's habits.
    A,
    /// Other plausible forms of every sign, with modifiers outside `a`'s ranges.
    B,
}

impl PerformanceFamily {
    pub const ALL: [PerformanceFamily; 3] = [
        PerformanceFamily::Classic,
        PerformanceFamily::A,
        PerformanceFamily::B,
    ];
    pub fn name(self) -> &'static str {
        match self {
            PerformanceFamily::Classic => "classic",
            PerformanceFamily::A => "a",
            PerformanceFamily::B => "b",
        }
    }
}

/// Where the camera is and what lens it has.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum CameraFamily {
    /// The original views: 1.4-3 m (recordings 1.8-3.2 m), 65-85 degree lens, near level.
    Standard,
    /// Close up with a wide-angle lens and loose framing: hands leave the image more often.
    Near,
    /// Further away with a narrower lens: the diver is small in the image.
    Far,
    /// The ROV above the diver looking down, rolled.
    Above,
}

impl CameraFamily {
    pub const ALL: [CameraFamily; 4] = [
        CameraFamily::Standard,
        CameraFamily::Near,
        CameraFamily::Far,
        CameraFamily::Above,
    ];
    pub fn name(self) -> &'static str {
        match self {
            CameraFamily::Standard => "standard",
            CameraFamily::Near => "near",
            CameraFamily::Far => "far",
            CameraFamily::Above => "above",
        }
    }

    /// View ranges of a clip.
    pub fn clip_ranges(self) -> ViewRanges {
        let base = ViewRanges::default();
        match self {
            CameraFamily::Standard => base,
            CameraFamily::Near => ViewRanges {
                distance: (0.9, 1.4),
                roll: 0.2,
                hfov_deg: (95.0, 115.0),
                centre_x: (0.3, 0.7),
                centre_y: (0.36, 0.64),
                ..base
            },
            CameraFamily::Far => ViewRanges {
                distance: (3.0, 4.5),
                pitch: 0.2,
                roll: 0.1,
                hfov_deg: (55.0, 70.0),
                ..base
            },
            CameraFamily::Above => ViewRanges {
                distance: (1.6, 3.0),
                pitch: 0.15,
                pitch_offset: 0.5,
                roll: 0.35,
                ..base
            },
        }
    }

    /// View ranges of a continuous recording (the ROV keeps a little further off while it waits).
    pub fn recording_ranges(self) -> ViewRanges {
        let distance = match self {
            CameraFamily::Standard => (1.8, 3.2),
            CameraFamily::Near => (1.1, 1.6),
            CameraFamily::Far => (3.2, 4.7),
            CameraFamily::Above => (1.9, 3.2),
        };
        ViewRanges {
            distance,
            ..self.clip_ranges()
        }
    }
}

/// A selection of families per axis.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Families {
    pub performances: Vec<PerformanceFamily>,
    pub cameras: Vec<CameraFamily>,
    /// Noise models; empty means the set's one `degrade` setting.
    pub noises: Vec<Degrade>,
    /// Non-command activity between signals; empty means hovering (and swimming) only, as originally.
    pub activities: Vec<ActivityFamily>,
}

impl Default for Families {
    /// The original generator: classic performances, standard camera, the set's `degrade`, no activity.
    fn default() -> Self {
        Families {
            performances: vec![PerformanceFamily::Classic],
            cameras: vec![CameraFamily::Standard],
            noises: Vec::new(),
            activities: Vec::new(),
        }
    }
}

/// The families one clip or recording was drawn from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Drawn {
    pub performance: PerformanceFamily,
    pub camera: CameraFamily,
    pub noise: Degrade,
}

/// A spec that does not parse; the message says what was expected.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("family spec {spec:?}: {reason}")]
pub struct SpecError {
    pub spec: String,
    pub reason: String,
}

fn pick<T: Copy>(list: &[T], rng: &mut impl Rng) -> Option<T> {
    match list {
        [] => None,
        [one] => Some(*one),
        _ => Some(list[rng.random_range(0..list.len())]),
    }
}

fn names<T: Copy>(list: &[T], name: fn(T) -> &'static str) -> String {
    list.iter().map(|x| name(*x)).collect::<Vec<_>>().join(",")
}

fn parse_list<T: Copy>(
    spec: &str,
    axis: &str,
    values: &str,
    all: &[T],
    name: fn(T) -> &'static str,
) -> Result<Vec<T>, SpecError> {
    let mut out: Vec<T> = Vec::new();
    for v in values.split(',').map(str::trim).filter(|v| !v.is_empty()) {
        if axis == "activity" && v.eq_ignore_ascii_case("none") {
            continue;
        }
        let found = all.iter().copied().find(|x| name(*x).eq_ignore_ascii_case(v));
        match found {
            Some(x) if !out.iter().any(|y| name(*y) == name(x)) => out.push(x),
            Some(_) => {}
            None => {
                return Err(SpecError {
                    spec: spec.to_string(),
                    reason: format!(
                        "{axis} family {v:?} is unknown; expected one of {}",
                        names(all, name).replace(',', ", ")
                    ),
                });
            }
        }
    }
    Ok(out)
}

impl Families {
    /// The transfer protocol's training side: performance `a`, standard and far cameras, the clean /
    /// tank / murky noise ladder, gear handling between signals.
    pub fn train() -> Families {
        Families {
            performances: vec![PerformanceFamily::A],
            cameras: vec![CameraFamily::Standard, CameraFamily::Far],
            noises: vec![Degrade::Clean, Degrade::Tank, Degrade::Murky],
            activities: vec![ActivityFamily::Gear],
        }
    }

    /// The transfer protocol's held-out side: every family [`Families::train`] leaves out.
    pub fn holdout() -> Families {
        Families {
            performances: vec![PerformanceFamily::B],
            cameras: vec![CameraFamily::Near, CameraFamily::Above],
            noises: vec![Degrade::Flicker, Degrade::Silt],
            activities: vec![ActivityFamily::Social, ActivityFamily::LookAlike],
        }
    }

    /// Every family of every axis (the classic performances excepted: their forms are in `a`).
    pub fn all() -> Families {
        Families {
            performances: vec![PerformanceFamily::A, PerformanceFamily::B],
            cameras: CameraFamily::ALL.to_vec(),
            noises: Degrade::ALL.to_vec(),
            activities: ActivityFamily::ALL.to_vec(),
        }
    }

    /// Parse a spec: a preset (`classic`, `train`, `holdout`, `all`) and/or `/`-separated
    /// `axis=family,family` parts, axes `perf`, `camera`, `noise`, `activity` (`activity=none` for
    /// none). Axes not named keep the preset's (or the default's) families.
    pub fn parse(spec: &str) -> Result<Families, SpecError> {
        let err = |reason: String| SpecError {
            spec: spec.to_string(),
            reason,
        };
        let mut fam = Families::default();
        for (i, part) in spec.split('/').map(str::trim).enumerate() {
            if part.is_empty() {
                continue;
            }
            let Some((axis, values)) = part.split_once('=') else {
                if i > 0 {
                    return Err(err(format!(
                        "{part:?}: only the first part may be a preset; later parts are axis=family,..."
                    )));
                }
                fam = match part.to_ascii_lowercase().as_str() {
                    "classic" | "default" => Families::default(),
                    "train" => Families::train(),
                    "holdout" => Families::holdout(),
                    "all" => Families::all(),
                    _ => {
                        return Err(err(format!(
                            "{part:?} is not a preset (classic, train, holdout, all) nor axis=family,..."
                        )));
                    }
                };
                continue;
            };
            let axis = axis.trim().to_ascii_lowercase();
            match axis.as_str() {
                "perf" | "performance" => {
                    fam.performances = parse_list(
                        spec,
                        "perf",
                        values,
                        &PerformanceFamily::ALL,
                        PerformanceFamily::name,
                    )?
                }
                "camera" => {
                    fam.cameras = parse_list(spec, "camera", values, &CameraFamily::ALL, CameraFamily::name)?
                }
                "noise" => fam.noises = parse_list(spec, "noise", values, &Degrade::ALL, Degrade::name)?,
                "activity" => {
                    fam.activities = parse_list(
                        spec,
                        "activity",
                        values,
                        &ActivityFamily::ALL,
                        ActivityFamily::name,
                    )?
                }
                _ => {
                    return Err(err(format!(
                        "axis {axis:?} is unknown; expected perf, camera, noise or activity"
                    )));
                }
            }
        }
        fam.validate().map_err(err)?;
        Ok(fam)
    }

    /// Every axis but noise and activity needs at least one family.
    pub fn validate(&self) -> Result<(), String> {
        if self.performances.is_empty() {
            return Err("perf: at least one performance family (classic, a, b)".into());
        }
        if self.cameras.is_empty() {
            return Err("camera: at least one camera family (standard, near, far, above)".into());
        }
        Ok(())
    }

    /// The noise models drawn from: the listed ones, else the set's `degrade`.
    pub fn noise_models(&self, degrade: Degrade) -> Vec<Degrade> {
        if self.noises.is_empty() {
            vec![degrade]
        } else {
            self.noises.clone()
        }
    }

    /// Draw the families of one clip or recording.
    pub fn draw(&self, degrade: Degrade, rng: &mut impl Rng) -> Drawn {
        Drawn {
            performance: self.draw_performance(rng),
            camera: pick(&self.cameras, rng).unwrap_or(CameraFamily::Standard),
            noise: pick(&self.noises, rng).unwrap_or(degrade),
        }
    }

    /// Draw a performance family (one per sign in a recording).
    pub fn draw_performance(&self, rng: &mut impl Rng) -> PerformanceFamily {
        pick(&self.performances, rng).unwrap_or(PerformanceFamily::Classic)
    }

    /// The spec string of this selection (parses back to it), with `degrade` written out when no
    /// noise model is listed.
    pub fn spec(&self, degrade: Degrade) -> String {
        let activity = if self.activities.is_empty() {
            "none".to_string()
        } else {
            names(&self.activities, ActivityFamily::name)
        };
        format!(
            "perf={}/camera={}/noise={}/activity={}",
            names(&self.performances, PerformanceFamily::name),
            names(&self.cameras, CameraFamily::name),
            names(&self.noise_models(degrade), Degrade::name),
            activity
        )
    }
}

impl fmt::Display for Families {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let noise = if self.noises.is_empty() {
            "(the set's degrade)".to_string()
        } else {
            names(&self.noises, Degrade::name)
        };
        let activity = if self.activities.is_empty() {
            "none".to_string()
        } else {
            names(&self.activities, ActivityFamily::name)
        };
        write!(
            f,
            "perf={}/camera={}/noise={noise}/activity={activity}",
            names(&self.performances, PerformanceFamily::name),
            names(&self.cameras, CameraFamily::name),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse_presets_and_overrides() {
        assert_eq!(Families::parse("classic").unwrap(), Families::default());
        assert_eq!(Families::parse("holdout").unwrap(), Families::holdout());
        let f = Families::parse("train/camera=near/activity=none").unwrap();
        assert_eq!(f.performances, vec![PerformanceFamily::A]);
        assert_eq!(f.cameras, vec![CameraFamily::Near]);
        assert!(f.activities.is_empty());
        assert_eq!(f.noises, Families::train().noises);
        let s = Families::holdout().spec(Degrade::Tank);
        assert_eq!(Families::parse(&s).unwrap(), Families::holdout());
    }

    #[test]
    fn bad_specs_name_what_was_expected() {
        let e = Families::parse("perf=c").unwrap_err();
        assert!(e.reason.contains("classic, a, b"), "{e}");
        assert!(Families::parse("lens=wide").unwrap_err().reason.contains("axis"));
        assert!(
            Families::parse("perf=a/train")
                .unwrap_err()
                .reason
                .contains("preset")
        );
        assert!(Families::parse("camera=").unwrap_err().reason.contains("camera"));
    }

    #[test]
    fn train_and_holdout_share_no_family() {
        let (t, h) = (Families::train(), Families::holdout());
        assert!(t.performances.iter().all(|p| !h.performances.contains(p)));
        assert!(t.cameras.iter().all(|p| !h.cameras.contains(p)));
        assert!(t.noises.iter().all(|p| !h.noises.contains(p)));
        assert!(t.activities.iter().all(|p| !h.activities.contains(p)));
    }
}
