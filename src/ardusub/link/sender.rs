//! The sender thread: GCS HEARTBEAT at `heartbeat_hz` and MANUAL_CONTROL at a steady `control_hz`, with
//! the fail-safe that turns a stale command, a silent vehicle or an overridden one into neutral sticks;
//! the requests for the vehicle's throttle parameters; and the disarm of a vehicle lost for too long.

use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega::{
    COMMAND_LONG_DATA, HEARTBEAT_DATA, MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavState, MavType,
    PARAM_REQUEST_READ_DATA,
};

use super::{COMMAND_RESEND, RECV_POLL, Shared, State, header, lock};
use crate::ardusub::manual_control::for_command;
use crate::ardusub::{ManualControl, Options};

/// Unanswered parameters are asked for again this often, until `param_timeout`.
const PARAM_RETRY: Duration = Duration::from_millis(500);
/// Disarms sent (one per [`COMMAND_RESEND`]) once the link has been lost for `loss_disarm_after`.
const LOSS_DISARM_SENDS: u32 = 5;

fn gcs_heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// The sticks to send now: the caller's command while the vehicle is alive, still engaged and the command
/// fresh, neutral otherwise. Returns the sticks and whether neutral was forced by the fail-safe.
fn sticks_now(st: &State, now: Instant, opts: &Options) -> (ManualControl, bool) {
    let alive = st.alive(now, opts.vehicle_timeout);
    let fresh = now.saturating_duration_since(st.command_at) <= opts.command_timeout;
    if alive && fresh && st.engagement.overridden.is_none() {
        (for_command(&st.command, &st.control_map(opts)), false)
    } else {
        (ManualControl::NEUTRAL, st.command.is_motion())
    }
}

/// A disarm is due: the link armed the vehicle and has heard nothing for `vehicle_timeout +
/// loss_disarm_after`.
fn loss_disarm_due(st: &State, now: Instant, opts: &Options) -> bool {
    let (Some(after), Some(last)) = (opts.loss_disarm_after, st.last_heartbeat) else {
        return false;
    };
    st.engagement.we_armed()
        && st.loss_disarms < LOSS_DISARM_SENDS
        && now.saturating_duration_since(last) >= opts.vehicle_timeout + after
}

pub(super) fn send_loop(shared: &Shared, opts: &Options) {
    let hb_period = opts.heartbeat_period();
    let ctrl_period = opts.control_period();
    let start = Instant::now();
    let (mut next_hb, mut next_ctrl, mut next_param, mut next_disarm) = (start, start, start, start);
    let send = |msg: &MavMessage| matches!(shared.wire.send(&header(opts), msg), Ok(n) if n > 0);
    while !shared.stop.load(Ordering::SeqCst) {
        let now = Instant::now();
        if now >= next_hb {
            let ok = send(&gcs_heartbeat());
            let mut st = lock(shared);
            if ok {
                st.stats.heartbeats_sent += 1
            } else {
                st.stats.send_errors += 1
            }
            next_hb = advance(next_hb, hb_period, now);
        }
        if now >= next_ctrl {
            let (sticks, forced, read) = {
                let st = lock(shared);
                let (sticks, forced) = sticks_now(&st, now, opts);
                (sticks, forced, st.command)
            };
            let ok = send(&MavMessage::MANUAL_CONTROL(sticks.to_mavlink(opts.target_system)));
            let mut st = lock(shared);
            if ok {
                st.stats.manual_control_sent += 1;
                st.stats.failsafe_neutral_sent += u64::from(forced);
                st.last_sent = Some(sticks);
            } else {
                st.stats.send_errors += 1;
            }
            next_ctrl = advance(next_ctrl, ctrl_period, now);
            // The socket is written outside the lock (a slow wire must not hold up the caller), so a stop
            // set while a motion was on its way would otherwise wait a whole period behind it.
            if !forced && read.is_motion() && !st.command.is_motion() {
                next_ctrl = Instant::now();
            }
        }
        if now >= next_param {
            request_params(shared, opts, now, &send);
            next_param = now + PARAM_RETRY;
        }
        if now >= next_disarm && loss_disarm_due(&lock(shared), now, opts) {
            let ok = send(&MavMessage::COMMAND_LONG(disarm(opts)));
            let mut st = lock(shared);
            st.loss_disarms += 1;
            st.engagement.disarm_requested();
            if ok {
                st.stats.disarms_unconfirmed += 1;
            } else {
                st.stats.send_errors += 1;
            }
            next_disarm = now + COMMAND_RESEND;
        }
        let wake = next_hb.min(next_ctrl);
        std::thread::sleep(wake.saturating_duration_since(Instant::now()).min(RECV_POLL));
    }
    // Leave the vehicle with centred sticks rather than the last motion.
    if send(&MavMessage::MANUAL_CONTROL(
        ManualControl::NEUTRAL.to_mavlink(opts.target_system),
    )) {
        let mut st = lock(shared);
        st.stats.manual_control_sent += 1;
        st.last_sent = Some(ManualControl::NEUTRAL);
    }
}

/// Once the vehicle has been heard, ask for every throttle parameter it has not answered yet, until
/// `param_timeout` after its first HEARTBEAT.
fn request_params(shared: &Shared, opts: &Options, now: Instant, send: &impl Fn(&MavMessage) -> bool) {
    let missing: Vec<&'static str> = {
        let mut st = lock(shared);
        st.settle_params(now, opts.param_timeout);
        if st.first_heartbeat.is_none() || st.params.settled() {
            return;
        }
        st.params.missing().collect()
    };
    let mut sent = 0;
    for name in missing {
        let msg = MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
            param_index: -1,
            target_system: opts.target_system,
            target_component: opts.target_component,
            param_id: name.into(),
        });
        sent += u64::from(send(&msg));
    }
    lock(shared).stats.param_requests += sent;
}

fn disarm(opts: &Options) -> COMMAND_LONG_DATA {
    COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        target_system: opts.target_system,
        target_component: opts.target_component,
        ..COMMAND_LONG_DATA::default()
    }
}

/// The next deadline on a fixed grid; after a stall, skip the missed slots instead of bursting.
fn advance(deadline: Instant, period: Duration, now: Instant) -> Instant {
    let next = deadline + period;
    if next <= now { now + period } else { next }
}

#[cfg(test)]
mod tests {
    use diverlink_fsm::Command;

    use super::*;
    use crate::ardusub::Override;

    fn live(now: Instant) -> State {
        let mut st = State::new(now);
        st.command = Command::Wrench {
            wrench: [0.5, 0.0, 0.0, 0.0, 0.0, 0.2],
        };
        st.last_heartbeat = Some(now);
        st.armed = true;
        st.mode = Some(2);
        st
    }

    #[test]
    fn stale_commands_and_silent_vehicles_give_neutral() {
        let opts = Options::default();
        let now = Instant::now();
        let mut st = live(now);
        assert_eq!(
            sticks_now(&st, now, &opts),
            (
                ManualControl {
                    x: 500,
                    y: 0,
                    z: 500,
                    r: 200
                },
                false
            )
        );
        let later = now + opts.command_timeout + Duration::from_millis(1);
        st.last_heartbeat = Some(later);
        assert_eq!(sticks_now(&st, later, &opts), (ManualControl::NEUTRAL, true));
        st.command_at = later;
        let silent = later + opts.vehicle_timeout;
        st.command_at = silent;
        assert_eq!(sticks_now(&st, silent, &opts), (ManualControl::NEUTRAL, true));
        st.command = Command::Hold;
        assert_eq!(sticks_now(&st, silent, &opts), (ManualControl::NEUTRAL, false));
    }

    #[test]
    fn an_overridden_vehicle_gets_neutral_whatever_the_command() {
        let opts = Options::default();
        let now = Instant::now();
        let mut st = live(now);
        st.engagement.overridden = Some(Override::Disarmed);
        assert_eq!(sticks_now(&st, now, &opts), (ManualControl::NEUTRAL, true));
    }

    #[test]
    fn a_lost_vehicle_we_armed_is_disarmed_a_few_times() {
        let opts = Options::default();
        let now = Instant::now();
        let mut st = live(now);
        let lost = now + opts.vehicle_timeout + opts.loss_disarm_after.unwrap();
        assert!(!loss_disarm_due(&st, lost, &opts), "not armed by us");
        st.engagement.armed_by_us();
        assert!(!loss_disarm_due(&st, lost - Duration::from_millis(1), &opts));
        assert!(loss_disarm_due(&st, lost, &opts));
        st.loss_disarms = LOSS_DISARM_SENDS;
        assert!(!loss_disarm_due(&st, lost, &opts));
        let never = Options {
            loss_disarm_after: None,
            ..Options::default()
        };
        st.loss_disarms = 0;
        assert!(!loss_disarm_due(&st, lost, &never));
    }

    #[test]
    fn the_send_grid_skips_missed_slots() {
        let t0 = Instant::now();
        let p = Duration::from_millis(100);
        assert_eq!(advance(t0, p, t0), t0 + p);
        assert_eq!(
            advance(t0, p, t0 + Duration::from_millis(350)),
            t0 + Duration::from_millis(450)
        );
    }
}
