//! The sender thread: GCS HEARTBEAT at `heartbeat_hz` and MANUAL_CONTROL at a steady `control_hz`, with
//! the fail-safe that turns a stale command or a silent vehicle into neutral sticks.

use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use mavlink::MavConnection;
use mavlink::dialects::ardupilotmega::{
    HEARTBEAT_DATA, MavAutopilot, MavMessage, MavModeFlag, MavState, MavType,
};

use super::{Conn, RECV_POLL, Shared, State, header, lock};
use crate::ardusub::manual_control::for_command;
use crate::ardusub::{ManualControl, Options};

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

/// The sticks to send now: the caller's command while the vehicle is alive and the command fresh,
/// neutral otherwise. Returns the sticks and whether neutral was forced by the fail-safe.
fn sticks_now(st: &State, now: Instant, opts: &Options) -> (ManualControl, bool) {
    let alive = st.alive(now, opts.vehicle_timeout);
    let fresh = now.saturating_duration_since(st.command_at) <= opts.command_timeout;
    if alive && fresh {
        (for_command(&st.command, &opts.control), false)
    } else {
        (ManualControl::NEUTRAL, st.command.is_motion())
    }
}

pub(super) fn send_loop(conn: &Conn, shared: &Shared, opts: &Options) {
    let hb_period = opts.heartbeat_period();
    let ctrl_period = opts.control_period();
    let start = Instant::now();
    let (mut next_hb, mut next_ctrl) = (start, start);
    let send = |msg: &MavMessage| matches!(conn.send(&header(opts), msg), Ok(n) if n > 0);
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
            let (sticks, forced) = sticks_now(&lock(shared), now, opts);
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

/// The next deadline on a fixed grid; after a stall, skip the missed slots instead of bursting.
fn advance(deadline: Instant, period: Duration, now: Instant) -> Instant {
    let next = deadline + period;
    if next <= now { now + period } else { next }
}

#[cfg(test)]
mod tests {
    use diverlink_fsm::Command;

    use super::*;
    use crate::ardusub::LinkStats;

    #[test]
    fn stale_commands_and_silent_vehicles_give_neutral() {
        let opts = Options::default();
        let now = Instant::now();
        let motion = Command::Wrench {
            wrench: [0.5, 0.0, 0.0, 0.0, 0.0, 0.2],
        };
        let mut st = State {
            command: motion,
            command_at: now,
            last_heartbeat: Some(now),
            armed: true,
            mode: Some(2),
            system_status: None,
            battery: None,
            last_sent: None,
            acks: Vec::new(),
            stats: LinkStats::default(),
        };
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
