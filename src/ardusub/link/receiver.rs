//! The receiver thread: every datagram goes through the inbound gate first; what passes updates the
//! vehicle's HEARTBEAT state (armed, mode, and whether it left the engagement), SYS_STATUS (battery),
//! COMMAND_ACK, PARAM_VALUE and the pilot gain, and wakes the callers waiting on them.

use std::io::ErrorKind;
use std::sync::atomic::Ordering;
use std::time::Instant;

use mavlink::MavHeader;
use mavlink::dialects::ardupilotmega::{MavMessage, MavModeFlag, MavType};

use super::inbound::{Accepted, Inbound};
use super::transport::DATAGRAM_MAX;
use super::{Ack, RECV_POLL, Shared, State, lock};
use crate::ardusub::{Battery, Options};

/// Acknowledgements kept for waiters.
const ACKS_KEPT: usize = 32;

pub(super) fn recv_loop(shared: &Shared, opts: &Options, mut inbound: Inbound) {
    let mut buf = vec![0u8; DATAGRAM_MAX];
    while !shared.stop.load(Ordering::SeqCst) {
        match shared.wire.recv(&mut buf) {
            Ok((from, n)) => {
                let accepted = inbound.accept(from, &buf[..n]);
                if let Some(peer) = accepted.locked {
                    shared.wire.lock_on(peer);
                }
                handle(shared, opts, accepted);
            }
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
            Err(_) => {
                lock(shared).stats.read_errors += 1;
                // Only a closed TCP stream fails like this, and it fails at once: don't spin on it.
                // (An empty UDP datagram is a zero-length read, judged by the gate, never an error.)
                std::thread::sleep(RECV_POLL);
            }
        }
    }
}

fn handle(shared: &Shared, opts: &Options, a: Accepted) {
    let now = Instant::now();
    let mut st = lock(shared);
    let s = &mut st.stats;
    s.malformed += u64::from(a.malformed);
    s.foreign_source += u64::from(a.foreign_source);
    s.bad_signature += u64::from(a.bad_signature);
    s.not_for_us += u64::from(a.not_for_us);
    s.ignored += u64::from(a.ignored);
    s.received += a.messages.len() as u64;
    let mut notify = false;
    for (header, msg) in a.messages {
        notify |= message(&mut st, opts, now, header, msg);
    }
    if notify {
        shared.changed.notify_all();
    }
}

/// Act on one message from the vehicle's system; returns whether waiters should look again.
fn message(st: &mut State, opts: &Options, now: Instant, header: MavHeader, msg: MavMessage) -> bool {
    // Other components of the vehicle (camera, companion, a second GCS bridge) send heartbeats, acks and
    // parameters too; only the autopilot's are about arming, modes and the throttle.
    let autopilot = header.component_id == opts.target_component;
    match msg {
        MavMessage::HEARTBEAT(hb) if autopilot && hb.mavtype != MavType::MAV_TYPE_GCS => {
            st.stats.vehicle_heartbeats += 1;
            st.first_heartbeat.get_or_insert(now);
            st.last_heartbeat = Some(now);
            st.loss_disarms = 0;
            st.armed = hb.base_mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
            st.mode = Some(hb.custom_mode);
            st.system_status = Some(hb.system_status as u8);
            let armed = st.armed;
            if st.engagement.observe(armed, hb.custom_mode).is_some() {
                st.stats.vehicle_overrides += 1;
            }
            true
        }
        MavMessage::SYS_STATUS(s) if autopilot => {
            st.stats.sys_status += 1;
            st.battery = Some(Battery {
                voltage_v: (s.voltage_battery != u16::MAX).then(|| f64::from(s.voltage_battery) / 1000.0),
                current_a: (s.current_battery >= 0).then(|| f64::from(s.current_battery) / 100.0),
                remaining_pct: u8::try_from(s.battery_remaining).ok().filter(|p| *p <= 100),
            });
            false
        }
        MavMessage::COMMAND_ACK(ack) if autopilot => {
            st.stats.command_acks += 1;
            if st.acks.len() >= ACKS_KEPT {
                st.acks.remove(0);
            }
            st.acks.push(Ack {
                command: ack.command,
                result: ack.result,
                at: now,
            });
            true
        }
        MavMessage::PARAM_VALUE(p) if autopilot => {
            let name = p.param_id.to_str().unwrap_or("");
            if st.params.set(name, p.param_value) {
                st.stats.param_values += 1;
                true
            } else {
                st.stats.ignored += 1;
                false
            }
        }
        MavMessage::NAMED_VALUE_FLOAT(v) if autopilot && v.name.to_str() == Ok("PilotGain") => {
            st.params.pilot_gain = Some(v.value).filter(|g| g.is_finite() && (0.1..=1.0).contains(g));
            false
        }
        _ => {
            st.stats.ignored += 1;
            false
        }
    }
}
