//! Arming, disarming and flight modes: COMMAND_LONG sent until the vehicle's HEARTBEAT shows the result,
//! and [`Link::engage`], which arms and sets the mode as one step and disarms again if the step fails.

use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega::{COMMAND_LONG_DATA, MavCmd, MavMessage, MavModeFlag, MavResult};

use super::{COMMAND_RESEND, Link, State, wait};
use crate::ardusub::{LinkError, LinkStatus, Mode};

/// Time between the disarms of [`Link::disarm_unconfirmed`].
const UNCONFIRMED_DISARM_GAP: Duration = Duration::from_millis(300);

impl Link {
    /// Arm (COMMAND_LONG 400, param1 = 1), confirmed by the armed flag of the vehicle's HEARTBEAT. From
    /// then on the link holds itself responsible: a vehicle that disarms on its own is an override, and
    /// the link disarms the vehicle after a long link loss and when it closes.
    pub fn arm(&self) -> Result<(), LinkError> {
        let cmd = self.command_long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0);
        self.command_until(
            "arm",
            cmd,
            |st| st.armed,
            |st| st.engagement.armed_by_us(),
            |st| format!("HEARTBEAT still shows {}", armed_word(st.armed)),
        )
    }

    /// Disarm (COMMAND_LONG 400, param1 = 0), confirmed by the vehicle's HEARTBEAT.
    pub fn disarm(&self) -> Result<(), LinkError> {
        self.lock().engagement.disarm_requested();
        let cmd = self.command_long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 0.0, 0.0);
        self.command_until(
            "disarm",
            cmd,
            |st| !st.armed,
            |_| {},
            |st| format!("HEARTBEAT still shows {}", armed_word(st.armed)),
        )
    }

    /// Change flight mode (COMMAND_LONG 176 DO_SET_MODE, custom mode), confirmed by `custom_mode` in the
    /// vehicle's HEARTBEAT. The confirmed mode is the one the vehicle must stay in (see [`Link::engage`]).
    pub fn set_mode(&self, mode: Mode) -> Result<(), LinkError> {
        let n = mode.number();
        let base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as f32;
        let cmd = self.command_long(MavCmd::MAV_CMD_DO_SET_MODE, base, n as f32);
        self.lock().engagement.mode_requested(n);
        let result = self.command_until(
            &format!("set mode {mode}"),
            cmd,
            |st| st.mode == Some(n),
            |_| {},
            |st| {
                format!(
                    "HEARTBEAT still shows {}",
                    st.mode.map_or_else(|| "no mode".to_string(), Mode::describe)
                )
            },
        );
        self.lock().engagement.mode_request_ended(n, result.is_ok());
        result
    }

    /// Take the vehicle: wait for its throttle parameters (or their timeout), arm when `arm` (else the
    /// pilot does), set `mode`, and from then on hold it there: if the vehicle leaves `mode` or disarms on
    /// its own, the link latches an override ([`LinkStatus::overridden`]), sends only neutral sticks and
    /// never asks for a mode again until the next `engage`. If the mode cannot be set after arming, the
    /// vehicle is disarmed again before the error returns.
    pub fn engage(&self, mode: Mode, arm: bool) -> Result<LinkStatus, LinkError> {
        self.engage_unless(mode, arm, || false)
            .map(|status| status.unwrap_or_else(|| self.link_status()))
    }

    /// [`Link::engage`], giving up between its steps once `stopped()` says so (a signal): `None` then,
    /// and a vehicle armed by the first step is left for the caller to disarm. A step under way (the wait
    /// for a confirmation) runs to its end with neutral sticks meanwhile.
    pub fn engage_unless(
        &self,
        mode: Mode,
        arm: bool,
        stopped: impl Fn() -> bool,
    ) -> Result<Option<LinkStatus>, LinkError> {
        self.wait_for_params();
        self.lock().engagement.restart();
        if stopped() {
            return Ok(None);
        }
        if arm {
            self.arm()?;
        }
        if stopped() {
            return Ok(None);
        }
        if let Err(cause) = self.set_mode(mode) {
            if !arm {
                return Err(cause);
            }
            let disarm = match self.disarm() {
                Ok(()) => "disarmed again".to_string(),
                Err(e) => {
                    self.disarm_unconfirmed(1);
                    format!("the disarm that followed failed too: {e}")
                }
            };
            return Err(LinkError::NotEngaged {
                cause: Box::new(cause),
                disarm,
            });
        }
        Ok(Some(self.link_status()))
    }

    /// Send a disarm up to `sends` times without requiring a live link, stopping once the vehicle shows
    /// disarmed: for when the orderly [`Link::disarm`] cannot run or has failed.
    pub(super) fn disarm_unconfirmed(&self, sends: u32) {
        self.lock().engagement.disarm_requested();
        let msg = MavMessage::COMMAND_LONG(self.command_long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 0.0, 0.0));
        for i in 0..sends {
            {
                let st = self.lock();
                if !st.engagement.we_armed() {
                    return;
                }
            }
            let sent = self.shared.wire.send(&self.header(), &msg);
            let mut st = self.lock();
            match sent {
                Ok(n) if n > 0 => st.stats.disarms_unconfirmed += 1,
                _ => st.stats.send_errors += 1,
            }
            if i + 1 < sends {
                let deadline = Instant::now() + UNCONFIRMED_DISARM_GAP;
                while st.engagement.we_armed() && Instant::now() < deadline {
                    st = wait(
                        &self.shared,
                        st,
                        deadline.saturating_duration_since(Instant::now()),
                    );
                }
            }
        }
    }

    fn command_long(&self, command: MavCmd, param1: f32, param2: f32) -> COMMAND_LONG_DATA {
        COMMAND_LONG_DATA {
            param1,
            param2,
            param3: 0.0,
            param4: 0.0,
            param5: 0.0,
            param6: 0.0,
            param7: 0.0,
            command,
            target_system: self.opts.target_system,
            target_component: self.opts.target_component,
            confirmation: 0,
        }
    }

    fn header(&self) -> mavlink::MavHeader {
        super::header(&self.opts)
    }

    /// Send `cmd` (again every second) until the vehicle's state satisfies `done` (then `on_done` runs
    /// under the same lock), a COMMAND_ACK rejects it, the vehicle falls silent, or `confirm_timeout`
    /// passes.
    fn command_until(
        &self,
        action: &str,
        mut cmd: COMMAND_LONG_DATA,
        done: impl Fn(&State) -> bool,
        on_done: impl FnOnce(&mut State),
        shows: impl Fn(&State) -> String,
    ) -> Result<(), LinkError> {
        let timeout = self.opts.confirm_timeout;
        let start = Instant::now();
        let deadline = start + timeout;
        let mut next_send = start;
        let mut accepted = false;
        loop {
            let now = Instant::now();
            let mut st = self.lock();
            if !st.alive(now, self.opts.vehicle_timeout) {
                return Err(match st.last_heartbeat {
                    None => LinkError::NoVehicle {
                        system: self.opts.target_system,
                        waited: start.elapsed(),
                    },
                    Some(t) => LinkError::LinkDown {
                        action: action.to_string(),
                        silent: now.saturating_duration_since(t),
                    },
                });
            }
            if done(&st) {
                on_done(&mut st);
                return Ok(());
            }
            // Only the autopilot's acknowledgements for us are kept (see the receiver).
            for ack in st
                .acks
                .iter()
                .filter(|a| a.command == cmd.command && a.at >= start)
            {
                match ack.result {
                    MavResult::MAV_RESULT_ACCEPTED => accepted = true,
                    MavResult::MAV_RESULT_IN_PROGRESS => {}
                    other => {
                        return Err(LinkError::Rejected {
                            action: action.to_string(),
                            result: format!("{other:?}"),
                        });
                    }
                }
            }
            if now >= deadline {
                let ack = if accepted {
                    "COMMAND_ACK accepted"
                } else {
                    "no COMMAND_ACK"
                };
                return Err(LinkError::Timeout {
                    action: action.to_string(),
                    waited: timeout,
                    detail: format!("{ack}, {}", shows(&st)),
                });
            }
            if now >= next_send {
                drop(st);
                self.shared
                    .wire
                    .send(&self.header(), &MavMessage::COMMAND_LONG(cmd.clone()))
                    .map_err(|e| LinkError::Send {
                        what: "COMMAND_LONG",
                        reason: e.to_string(),
                    })?;
                cmd.confirmation = cmd.confirmation.saturating_add(1);
                next_send = now + COMMAND_RESEND;
                continue;
            }
            let until = next_send.min(deadline);
            drop(wait(&self.shared, st, until.saturating_duration_since(now)));
        }
    }
}

fn armed_word(armed: bool) -> &'static str {
    if armed { "armed" } else { "disarmed" }
}
