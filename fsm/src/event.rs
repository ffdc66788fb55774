//! What the mission hears: gesture decisions, diver observations, vehicle status, operator input and time.

use serde::{Deserialize, Serialize};

use crate::gesture::Gesture;

/// One input to [`crate::Mission::handle`].
///
/// Time only moves with [`Event::Tick`]; every other event is stamped with the latest tick's time (events
/// that arrive before the first tick are stamped with the first tick's time).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Event {
    /// A fused, debounced decision from the arbitration engine (`Gesture::None` = no gesture).
    ///
    /// `fired` is the source's own verdict on whether this decision is a new command: `Some(true)` on
    /// the step its decision policy fires `gesture`, `Some(false)` on the steps that only report the
    /// gesture still active. With `Some(_)` the mission acts on a gesture other than STOP exactly on
    /// `Some(true)`, so one fire is one command however the confidence moves while it stays active.
    /// `None` (a source with no policy, e.g. a replayed decision file; the default when deserialising)
    /// leaves it to the mission's own gate (`decisions.*`). STOP is level-triggered either way
    /// (docs/mission.md, "Gestures").
    Decision {
        gesture: Gesture,
        confidence: f32,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        fired: Option<bool>,
    },
    /// The decision stream stalled (the engine produced its "no decision" state).
    NoDecision,
    /// The diver's bounding box in this camera frame, or `None` when no diver is detected.
    Diver(Option<DiverBox>),
    /// The vehicle link's view of the vehicle.
    Vehicle(VehicleStatus),
    /// The human operator (surface supervisor).
    Operator(Operator),
    /// The periodic control tick, with the current time in seconds (any monotonic origin).
    Tick { now: f64 },
}

/// A diver as the camera sees her: the box around everything detected of her, in normalised image
/// coordinates (centre `(cx, cy)` and size `(w, h)`, all in [0, 1], y growing downwards as in image rows),
/// and, when the observation holds one, a trustworthy distance cue (`scale`).
///
/// The box says where the diver is (the controller centres it); only `scale` says how far. The two differ
/// because a box spans whatever happens to be detected: with only the hands in view it is a fraction of
/// the diver, and read as a distance it would put her far away while she is within reach.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DiverBox {
    pub cx: f64,
    pub cy: f64,
    pub w: f64,
    pub h: f64,
    /// The diver's apparent size, in the units of the mission's box sizes (`follow.target_size`,
    /// `follow.standoff_size`, `approach.engage_size`, `motion.me_size`), estimated from body proportions
    /// that are actually in view; `None` when the observation holds no trustworthy distance cue. Every
    /// distance rule reads this, never the box's extent, and without it the vehicle does not surge
    /// towards the diver. Missing in serialised input = `None` (no distance), the safe side.
    #[serde(default)]
    pub scale: Option<f64>,
}

impl DiverBox {
    /// The box from its corners (e.g. a keypoint frame's extent), clipped to the image, with no distance
    /// cue (see [`DiverBox::with_scale`]); `None` when nothing of it lies inside the image or a corner is
    /// not finite.
    pub fn from_corners(x_min: f64, y_min: f64, x_max: f64, y_max: f64) -> Option<DiverBox> {
        if ![x_min, y_min, x_max, y_max].iter().all(|v| v.is_finite()) {
            return None;
        }
        let (x0, x1) = (x_min.clamp(0.0, 1.0), x_max.clamp(0.0, 1.0));
        let (y0, y1) = (y_min.clamp(0.0, 1.0), y_max.clamp(0.0, 1.0));
        (x1 > x0 && y1 > y0).then(|| DiverBox {
            cx: (x0 + x1) / 2.0,
            cy: (y0 + y1) / 2.0,
            w: x1 - x0,
            h: y1 - y0,
            scale: None,
        })
    }

    /// The same box with this distance cue.
    pub fn with_scale(self, scale: Option<f64>) -> DiverBox {
        DiverBox { scale, ..self }
    }

    /// The box's linear extent, `sqrt(w * h)`. Not a distance cue (see [`DiverBox::scale`]).
    pub fn size(&self) -> f64 {
        (self.w * self.h).sqrt()
    }

    /// True when every field is finite, the centre lies in the image, the size is positive and at most
    /// the whole image, and a scale, if any, is positive. A box failing this is treated as "no diver" (and
    /// noted in the log).
    pub fn is_valid(&self) -> bool {
        let unit = |v: f64| v.is_finite() && (0.0..=1.0).contains(&v);
        let scale_ok = self.scale.is_none_or(|s| s.is_finite() && s > 0.0);
        unit(self.cx)
            && unit(self.cy)
            && unit(self.w)
            && unit(self.h)
            && self.w > 0.0
            && self.h > 0.0
            && scale_ok
    }
}

/// The vehicle as the MAVLink link sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct VehicleStatus {
    pub armed: bool,
    /// ArduSub custom mode number from the vehicle's HEARTBEAT, when known.
    pub mode: Option<u32>,
    /// False once the vehicle has been silent for the link's vehicle timeout.
    pub link_alive: bool,
    /// The vehicle left the mode or armed state the link put it in (its pilot took over, or a vehicle
    /// fail-safe such as ArduSub's fall-back to MANUAL on a depth-sensor failure). The link latches it
    /// until it engages the vehicle again; the mission goes to Failsafe.
    #[serde(default)]
    pub overridden: bool,
}

/// Commands from the operator at the surface.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Operator {
    /// Start (or restart after Stopped / Failsafe): the mission goes to Search once its inputs are live.
    Start,
    /// Abort: stop and hold, whatever the mission is doing; only a new `Start` leaves.
    Abort,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corners_are_clipped_to_the_image() {
        let b = DiverBox::from_corners(-0.2, 0.1, 0.6, 1.3).unwrap();
        assert!(
            (b.cx - 0.3).abs() < 1e-12 && (b.w - 0.6).abs() < 1e-12 && (b.h - 0.9).abs() < 1e-12,
            "{b:?}"
        );
        assert!(b.is_valid());
        assert_eq!(DiverBox::from_corners(1.2, 0.1, 1.5, 0.5), None);
        assert_eq!(DiverBox::from_corners(0.1, f64::NAN, 0.5, 0.5), None);
        assert!(
            !DiverBox {
                cx: 0.5,
                cy: 0.5,
                w: 0.0,
                h: 0.2,
                scale: None,
            }
            .is_valid()
        );
    }

    #[test]
    fn a_scale_must_be_positive_and_finite_and_may_be_missing() {
        let b = DiverBox::from_corners(0.4, 0.4, 0.6, 0.6).unwrap();
        assert_eq!(b.scale, None);
        assert!(b.is_valid());
        assert!(b.with_scale(Some(0.3)).is_valid());
        for bad in [0.0, -0.1, f64::NAN, f64::INFINITY] {
            assert!(!b.with_scale(Some(bad)).is_valid(), "{bad}");
        }
    }

    #[test]
    fn a_serialised_decision_without_fired_has_no_policy_verdict() {
        let ev: Event =
            toml::from_str("kind = \"decision\"\ngesture = \"ASCEND\"\nconfidence = 0.8\n").unwrap();
        assert_eq!(
            ev,
            Event::Decision {
                gesture: Gesture::Ascend,
                confidence: 0.8,
                fired: None
            }
        );
        let ev: Event =
            toml::from_str("kind = \"decision\"\ngesture = \"ASCEND\"\nconfidence = 0.8\nfired = true\n")
                .unwrap();
        assert!(
            matches!(
                ev,
                Event::Decision {
                    fired: Some(true),
                    ..
                }
            ),
            "{ev:?}"
        );
    }

    #[test]
    fn a_serialised_box_without_a_scale_has_no_distance_cue() {
        let b: DiverBox = toml::from_str("cx = 0.5\ncy = 0.5\nw = 0.1\nh = 0.1\n").unwrap();
        assert_eq!(b.scale, None);
    }
}
