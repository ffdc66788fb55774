//! What the link asked of the vehicle (a flight mode, being armed) and whether the vehicle still does it.
//!
//! ArduSub leaves the mode it was given on its own (a failed depth sensor drops ALT_HOLD to MANUAL, where
//! a heave offset is raw throttle), and its pilot can switch modes or disarm at any time. Once a HEARTBEAT
//! shows either, the engagement is over: the link latches an [`Override`], sends only neutral sticks and
//! never asks for the mode again, until the caller engages anew. It also stops holding itself responsible
//! for the arming: whoever took the vehicle keeps it armed or not (no disarm on link loss or close; ArduSub's
//! own pilot-input fail-safe disarms a vehicle nobody drives).

use crate::ardusub::Override;

/// Who is responsible for the vehicle being armed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(super) enum Arming {
    /// The link did not arm it (or it has been seen disarmed since).
    #[default]
    NotOurs,
    /// The link armed it and expects it to stay armed.
    Armed,
    /// The link armed it and has asked for a disarm, not yet seen.
    Disarming,
}

#[derive(Debug, Default)]
pub(super) struct Engagement {
    /// The mode the link set and saw confirmed.
    pub(super) mode: Option<u32>,
    /// A mode change the link is waiting for.
    pending_mode: Option<u32>,
    pub(super) arming: Arming,
    pub(super) overridden: Option<Override>,
}

impl Engagement {
    /// A new explicit engagement: forget the last one's mode and its override.
    pub(super) fn restart(&mut self) {
        self.mode = None;
        self.pending_mode = None;
        self.overridden = None;
    }

    pub(super) fn mode_requested(&mut self, mode: u32) {
        self.pending_mode = Some(mode);
    }

    /// The wait for `mode` ended, `confirmed` or not.
    pub(super) fn mode_request_ended(&mut self, mode: u32, confirmed: bool) {
        if confirmed {
            self.mode = Some(mode);
        }
        if self.pending_mode == Some(mode) {
            self.pending_mode = None;
        }
    }

    pub(super) fn armed_by_us(&mut self) {
        self.arming = Arming::Armed;
    }

    /// The link itself asks for a disarm: seeing it disarmed is then no override.
    pub(super) fn disarm_requested(&mut self) {
        if self.arming == Arming::Armed {
            self.arming = Arming::Disarming;
        }
    }

    /// The link armed the vehicle and has not seen it disarmed since.
    pub(super) fn we_armed(&self) -> bool {
        self.arming != Arming::NotOurs
    }

    /// A vehicle HEARTBEAT. Returns the override it reveals, the first time only (it stays latched).
    pub(super) fn observe(&mut self, armed: bool, mode: u32) -> Option<Override> {
        if self.pending_mode == Some(mode) {
            self.mode = Some(mode);
            self.pending_mode = None;
        }
        let mut found = None;
        if !armed {
            if self.arming == Arming::Armed {
                found = Some(Override::Disarmed);
            }
            self.arming = Arming::NotOurs;
        }
        if let Some(commanded) = self.mode
            && commanded != mode
            && self.pending_mode != Some(mode)
        {
            found = found.or(Some(Override::ModeChanged {
                commanded,
                reported: mode,
            }));
        }
        match (found, self.overridden) {
            (Some(o), None) => {
                self.overridden = Some(o);
                self.arming = Arming::NotOurs;
                Some(o)
            }
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MANUAL: u32 = 19;
    const ALT_HOLD: u32 = 2;

    fn engaged() -> Engagement {
        let mut e = Engagement::default();
        e.armed_by_us();
        e.mode_requested(ALT_HOLD);
        assert_eq!(
            e.observe(true, MANUAL),
            None,
            "old mode while the change is on its way"
        );
        assert_eq!(e.observe(true, ALT_HOLD), None);
        e.mode_request_ended(ALT_HOLD, true);
        e
    }

    #[test]
    fn leaving_the_commanded_mode_is_an_override_latched_once() {
        let mut e = engaged();
        assert_eq!(e.observe(true, ALT_HOLD), None);
        assert_eq!(
            e.observe(true, MANUAL),
            Some(Override::ModeChanged {
                commanded: ALT_HOLD,
                reported: MANUAL
            })
        );
        assert!(!e.we_armed(), "the pilot has the vehicle now");
        // Back in ALT_HOLD (the pilot's doing): still overridden, and not reported again.
        assert_eq!(e.observe(true, ALT_HOLD), None);
        assert!(e.overridden.is_some());
        e.restart();
        assert!(e.overridden.is_none() && e.mode.is_none());
    }

    #[test]
    fn disarming_on_its_own_is_an_override_but_not_when_asked() {
        let mut e = engaged();
        assert_eq!(e.observe(false, ALT_HOLD), Some(Override::Disarmed));
        assert!(!e.we_armed());
        let mut e = engaged();
        e.disarm_requested();
        assert!(e.we_armed());
        assert_eq!(e.observe(false, ALT_HOLD), None);
        assert!(!e.we_armed());
    }

    #[test]
    fn our_own_mode_changes_are_not_overrides() {
        let mut e = engaged();
        e.mode_requested(0);
        assert_eq!(e.observe(true, ALT_HOLD), None);
        assert_eq!(e.observe(true, 0), None);
        assert_eq!(e.mode, Some(0));
        // A third mode while ours is on its way is still the pilot's.
        e.mode_requested(ALT_HOLD);
        assert!(e.observe(true, MANUAL).is_some());
    }

    #[test]
    fn nothing_is_expected_before_the_link_commands_anything() {
        let mut e = Engagement::default();
        assert_eq!(e.observe(false, MANUAL), None);
        assert_eq!(e.observe(true, 0), None);
        assert!(!e.we_armed());
    }
}
