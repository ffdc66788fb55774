//! The receiver thread: tracks the vehicle's HEARTBEAT (armed, mode), SYS_STATUS (battery) and
//! COMMAND_ACK, and wakes the callers waiting on them.

use std::io::ErrorKind;
use std::sync::atomic::Ordering;
use std::time::Instant;

use mavlink::dialects::ardupilotmega::{MavMessage, MavModeFlag, MavType};
use mavlink::error::MessageReadError;
use mavlink::{MavConnection, MavHeader};

use super::{Ack, Conn, RECV_POLL, Shared, lock};
use crate::ardusub::{Battery, Options};

/// Acknowledgements kept for waiters.
const ACKS_KEPT: usize = 32;

pub(super) fn recv_loop(conn: &Conn, shared: &Shared, opts: &Options) {
    while !shared.stop.load(Ordering::SeqCst) {
        match conn.recv() {
            Ok((header, msg)) => handle(shared, opts, header, msg),
            Err(MessageReadError::Io(e))
                if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
            Err(MessageReadError::Io(_)) => {
                lock(shared).stats.read_errors += 1;
                // A closed TCP stream fails at once; don't spin on it.
                std::thread::sleep(RECV_POLL);
            }
            Err(MessageReadError::Parse(_)) => lock(shared).stats.malformed += 1,
        }
    }
}

fn handle(shared: &Shared, opts: &Options, header: MavHeader, msg: MavMessage) {
    let now = Instant::now();
    let mut st = lock(shared);
    st.stats.received += 1;
    if header.system_id != u32::from(opts.target_system) {
        st.stats.ignored += 1;
        return;
    }
    match msg {
        // Other components of the vehicle (camera, companion, a second GCS bridge) send heartbeats too;
        // only the autopilot's says armed and mode.
        MavMessage::HEARTBEAT(hb)
            if header.component_id == opts.target_component && hb.mavtype != MavType::MAV_TYPE_GCS =>
        {
            st.stats.vehicle_heartbeats += 1;
            st.last_heartbeat = Some(now);
            st.armed = hb.base_mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
            st.mode = Some(hb.custom_mode);
            st.system_status = Some(hb.system_status as u8);
            shared.changed.notify_all();
        }
        MavMessage::SYS_STATUS(s) if header.component_id == opts.target_component => {
            st.stats.sys_status += 1;
            st.battery = Some(Battery {
                voltage_v: (s.voltage_battery != u16::MAX).then(|| f64::from(s.voltage_battery) / 1000.0),
                current_a: (s.current_battery >= 0).then(|| f64::from(s.current_battery) / 100.0),
                remaining_pct: u8::try_from(s.battery_remaining).ok().filter(|p| *p <= 100),
            });
        }
        MavMessage::COMMAND_ACK(ack) => {
            st.stats.command_acks += 1;
            if st.acks.len() >= ACKS_KEPT {
                st.acks.remove(0);
            }
            st.acks.push(Ack {
                command: ack.command,
                result: ack.result,
                at: now,
            });
            shared.changed.notify_all();
        }
        _ => st.stats.ignored += 1,
    }
}
