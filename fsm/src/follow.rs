//! The bounding-box controller behind Approach, ME and Following.
//!
//! After Islam, Fulton and Sattar's diver-following controller (RA-L 2019; gains from LoCO-AUV
//! `bbox_yaw_pitch_ctr_pid_params_DIVER.yaml`): proportional yaw on the horizontal offset of the box
//! centre, heave (BlueROV2 has no active pitch) on the vertical offset, and surge on the diver's apparent
//! size against a target size. Unlike the original, the size is not the box's extent but the observation's
//! distance cue ([`DiverBox::scale`]), and surge is clamped by a stand-off: at or above the stand-off size,
//! or with no distance cue at all, the vehicle never surges forward, and it backs off only as far as
//! `follow.max_backoff` allows.

use crate::command::{Wrench, axis};
use crate::config::FollowConfig;
use crate::event::DiverBox;

fn deadzone(e: f64, dz: f64) -> f64 {
    if e.abs() <= dz { 0.0 } else { e }
}

/// The controller's wrench for a diver observation, closing towards `target_size` (in the units of
/// [`DiverBox::scale`]).
///
/// Errors (all dimensionless): yaw `cx - 0.5`, heave `0.5 - cy` (box above centre = go up), surge
/// `(target_size - scale) / target_size` (1 for a vanishing diver, 0 at target, negative when too close).
/// Without a scale there is no surge error and no surge: closing in could reach the diver, and backing
/// off from a diver who may be far away is as blind; centring goes on.
pub fn track(cfg: &FollowConfig, b: &DiverBox, target_size: f64) -> Wrench {
    let mut w = Wrench::zeros();
    w[axis::YAW] = (cfg.kp_yaw * deadzone(b.cx - 0.5, cfg.deadzone_yaw)).clamp(-1.0, 1.0);
    w[axis::HEAVE] = (cfg.kp_heave * deadzone(0.5 - b.cy, cfg.deadzone_heave)).clamp(-1.0, 1.0);
    if let Some(scale) = b.scale {
        let e = (target_size - scale) / target_size;
        w[axis::SURGE] = standoff(
            cfg,
            Some(scale),
            (cfg.kp_surge * deadzone(e, cfg.deadzone_surge)).clamp(-1.0, 1.0),
        );
    }
    w
}

/// Enforce the stand-off on a surge request for a diver of this apparent size ([`DiverBox::scale`]): no
/// forward surge at or above the stand-off size or when the size is unknown, and never more reverse than
/// `max_backoff`.
pub fn standoff(cfg: &FollowConfig, scale: Option<f64>, surge: f64) -> f64 {
    let s = surge.max(-cfg.max_backoff);
    match scale {
        Some(z) if z < cfg.standoff_size => s,
        _ => s.min(0.0),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn boxed(cx: f64, cy: f64, size: f64) -> DiverBox {
        DiverBox {
            cx,
            cy,
            w: size,
            h: size,
            scale: Some(size),
        }
    }

    #[test]
    fn signs_follow_the_offsets() {
        let cfg = FollowConfig::default();
        let w = track(&cfg, &boxed(0.8, 0.2, 0.1), cfg.target_size);
        assert!(
            w[axis::YAW] > 0.0 && w[axis::HEAVE] > 0.0 && w[axis::SURGE] > 0.0,
            "{w}"
        );
        let w = track(&cfg, &boxed(0.2, 0.8, 0.35), cfg.target_size);
        assert!(
            w[axis::YAW] < 0.0 && w[axis::HEAVE] < 0.0 && w[axis::SURGE] < 0.0,
            "{w}"
        );
    }

    #[test]
    fn dead_zones_hold_still_at_target() {
        let cfg = FollowConfig::default();
        let w = track(&cfg, &boxed(0.51, 0.48, cfg.target_size), cfg.target_size);
        assert_eq!(w, Wrench::zeros());
    }

    #[test]
    fn never_forward_past_the_standoff() {
        let mut cfg = FollowConfig {
            max_backoff: 0.0,
            ..FollowConfig::default()
        };
        // Even a target beyond the stand-off cannot pull the vehicle in.
        let w = track(&cfg, &boxed(0.5, 0.5, cfg.standoff_size), 0.9);
        assert_eq!(w[axis::SURGE], 0.0);
        let w = track(&cfg, &boxed(0.5, 0.5, 0.9), cfg.target_size);
        assert_eq!(w[axis::SURGE], 0.0, "no back-off when max_backoff is 0");
        cfg.max_backoff = 0.2;
        let w = track(&cfg, &boxed(0.5, 0.5, 0.9), cfg.target_size);
        assert_eq!(w[axis::SURGE], -0.2);
    }

    #[test]
    fn no_distance_cue_means_no_surge_but_centring() {
        let cfg = FollowConfig::default();
        // A tiny box (hands only) far right of centre: it would read as a distant diver.
        let hands = DiverBox {
            scale: None,
            ..boxed(0.8, 0.2, 0.05)
        };
        let w = track(&cfg, &hands, cfg.target_size);
        assert_eq!(w[axis::SURGE], 0.0, "{w}");
        assert!(w[axis::YAW] > 0.0 && w[axis::HEAVE] > 0.0, "{w}");
        // An open-loop forward request is held back too, a reverse one only to max_backoff.
        assert_eq!(standoff(&cfg, None, 0.3), 0.0);
        assert_eq!(standoff(&cfg, None, -0.5), -cfg.max_backoff);
    }
}
