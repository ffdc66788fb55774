//! The link itself: one MAVLink connection, a sender thread and a receiver thread.
//!
//! This file holds the [`Link`] handle and the state the threads share; `address` parses and opens the
//! connection, `sender` and `receiver` are the two threads.

mod address;
mod receiver;
mod sender;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use diverlink_fsm::{Command, VehicleStatus};
use mavlink::dialects::ardupilotmega::{COMMAND_LONG_DATA, MavCmd, MavMessage, MavModeFlag, MavResult};
use mavlink::{Connection, MavConnection, MavHeader};

use self::address::{open, parse_address};
use self::receiver::recv_loop;
use self::sender::send_loop;
use super::signing::SigningKey;
use super::{Battery, LinkError, LinkStats, LinkStatus, ManualControl, Mode, Options};

/// How long the receiver blocks before checking for shutdown.
const RECV_POLL: Duration = Duration::from_millis(100);
/// Commands still unconfirmed are sent again this often.
const COMMAND_RESEND: Duration = Duration::from_secs(1);

type Conn = Connection<MavMessage>;

/// A connection to an ArduSub vehicle as its ground control station.
///
/// Dropping the link (or calling [`Link::close`]) sends a final neutral MANUAL_CONTROL and stops both
/// threads; it does not disarm (the caller decides, see [`Link::disarm`]).
pub struct Link {
    shared: Arc<Shared>,
    conn: Arc<Conn>,
    opts: Options,
    address: String,
    threads: Vec<JoinHandle<()>>,
}

struct Shared {
    state: Mutex<State>,
    /// Notified on every vehicle HEARTBEAT and COMMAND_ACK.
    changed: Condvar,
    stop: AtomicBool,
}

struct Ack {
    command: MavCmd,
    result: MavResult,
    at: Instant,
}

struct State {
    command: Command,
    command_at: Instant,
    last_heartbeat: Option<Instant>,
    armed: bool,
    mode: Option<u32>,
    system_status: Option<u8>,
    battery: Option<Battery>,
    last_sent: Option<ManualControl>,
    acks: Vec<Ack>,
    stats: LinkStats,
}

impl State {
    fn alive(&self, now: Instant, timeout: Duration) -> bool {
        self.last_heartbeat
            .is_some_and(|t| now.saturating_duration_since(t) < timeout)
    }
}

impl Link {
    /// Open `address` (`udpin:0.0.0.0:14550`, `udpout:192.168.2.1:14550`, `tcpout:127.0.0.1:5777`) and start
    /// the sender and receiver threads. Returns at once; see [`Link::wait_for_vehicle`].
    pub fn connect(address: &str, opts: Options) -> Result<Link, LinkError> {
        opts.validate()?;
        let (transport, host_port) = parse_address(address)?;
        let key = opts
            .signing_key
            .as_deref()
            .map(SigningKey::from_file)
            .transpose()?;
        let mut conn = open(address, transport, &host_port)?;
        // MAVLink 2 out; in, v1 is accepted too (an older companion may speak it) unless signing is on
        // without accept_unsigned, where the signature check drops it.
        conn.set_protocol_version(mavlink::MavlinkVersion::V2);
        conn.set_allow_recv_any_version(true);
        if let Some(key) = &key {
            conn.setup_signing(Some(key.config(opts.signing_link_id, opts.accept_unsigned)));
        }
        let conn = Arc::new(conn);
        let shared = Arc::new(Shared {
            state: Mutex::new(State {
                command: Command::Neutral,
                command_at: Instant::now(),
                last_heartbeat: None,
                armed: false,
                mode: None,
                system_status: None,
                battery: None,
                last_sent: None,
                acks: Vec::new(),
                stats: LinkStats::default(),
            }),
            changed: Condvar::new(),
            stop: AtomicBool::new(false),
        });
        let spawn = |name: &str, f: Box<dyn FnOnce() + Send>| {
            std::thread::Builder::new()
                .name(name.into())
                .spawn(f)
                .map_err(|e| LinkError::Connect {
                    address: address.to_string(),
                    source: std::io::Error::other(format!("cannot start the {name} thread: {e}")),
                })
        };
        let sender = {
            let (conn, shared, opts) = (conn.clone(), shared.clone(), opts.clone());
            spawn("mavlink-send", Box::new(move || send_loop(&conn, &shared, &opts)))?
        };
        let receiver = {
            let (conn, inner, opts) = (conn.clone(), shared.clone(), opts.clone());
            match spawn("mavlink-recv", Box::new(move || recv_loop(&conn, &inner, &opts))) {
                Ok(h) => h,
                Err(e) => {
                    shared.stop.store(true, Ordering::SeqCst);
                    let _ = sender.join();
                    return Err(e);
                }
            }
        };
        Ok(Link {
            shared,
            conn,
            opts,
            address: address.to_string(),
            threads: vec![sender, receiver],
        })
    }

    pub fn address(&self) -> &str {
        &self.address
    }

    pub fn options(&self) -> &Options {
        &self.opts
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        lock(&self.shared)
    }

    /// What the sender thread sends from its next tick on. Call it at least every `command_timeout`:
    /// a command older than that is replaced by neutral.
    pub fn set_command(&self, c: Command) {
        let mut st = self.lock();
        st.command = c;
        st.command_at = Instant::now();
    }

    /// The mission's view of the vehicle.
    pub fn status(&self) -> VehicleStatus {
        self.link_status().vehicle()
    }

    /// Everything the link knows, with its counters.
    pub fn link_status(&self) -> LinkStatus {
        let now = Instant::now();
        let st = self.lock();
        LinkStatus {
            vehicle_seen: st.last_heartbeat.is_some(),
            link_alive: st.alive(now, self.opts.vehicle_timeout),
            armed: st.armed,
            mode: st.mode,
            system_status: st.system_status,
            since_heartbeat: st.last_heartbeat.map(|t| now.saturating_duration_since(t)),
            battery: st.battery,
            last_sent: st.last_sent,
            stats: st.stats,
        }
    }

    pub fn stats(&self) -> LinkStats {
        self.lock().stats
    }

    /// Block until a vehicle HEARTBEAT arrives (or has arrived and the link is alive).
    pub fn wait_for_vehicle(&self, timeout: Duration) -> Result<LinkStatus, LinkError> {
        let start = Instant::now();
        let mut st = self.lock();
        loop {
            if st.alive(Instant::now(), self.opts.vehicle_timeout) {
                drop(st);
                return Ok(self.link_status());
            }
            let left = timeout.saturating_sub(start.elapsed());
            if left.is_zero() {
                return Err(LinkError::NoVehicle {
                    system: self.opts.target_system,
                    waited: timeout,
                });
            }
            st = wait(&self.shared, st, left);
        }
    }

    /// Arm (COMMAND_LONG 400, param1 = 1), confirmed by the armed flag of the vehicle's HEARTBEAT.
    pub fn arm(&self) -> Result<(), LinkError> {
        self.set_armed(true)
    }

    /// Disarm (COMMAND_LONG 400, param1 = 0), confirmed by the vehicle's HEARTBEAT.
    pub fn disarm(&self) -> Result<(), LinkError> {
        self.set_armed(false)
    }

    fn set_armed(&self, arm: bool) -> Result<(), LinkError> {
        let action = if arm { "arm" } else { "disarm" };
        let cmd = self.command_long(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            if arm { 1.0 } else { 0.0 },
            0.0,
        );
        self.command_until(
            action,
            cmd,
            |st| st.armed == arm,
            |st| {
                format!(
                    "HEARTBEAT still shows {}",
                    if st.armed { "armed" } else { "disarmed" }
                )
            },
        )
    }

    /// Change flight mode (COMMAND_LONG 176 DO_SET_MODE, custom mode), confirmed by `custom_mode` in the
    /// vehicle's HEARTBEAT.
    pub fn set_mode(&self, mode: Mode) -> Result<(), LinkError> {
        let n = mode.number();
        let base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as f32;
        let cmd = self.command_long(MavCmd::MAV_CMD_DO_SET_MODE, base, n as f32);
        self.command_until(
            &format!("set mode {mode}"),
            cmd,
            |st| st.mode == Some(n),
            |st| {
                format!(
                    "HEARTBEAT still shows {}",
                    st.mode.map_or_else(|| "no mode".to_string(), Mode::describe)
                )
            },
        )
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

    /// Send `cmd` (again every second) until the vehicle's state satisfies `done`, a COMMAND_ACK rejects
    /// it, the vehicle falls silent, or `confirm_timeout` passes.
    fn command_until(
        &self,
        action: &str,
        mut cmd: COMMAND_LONG_DATA,
        done: impl Fn(&State) -> bool,
        shows: impl Fn(&State) -> String,
    ) -> Result<(), LinkError> {
        let timeout = self.opts.confirm_timeout;
        let start = Instant::now();
        let deadline = start + timeout;
        let mut next_send = start;
        let mut accepted = false;
        loop {
            let now = Instant::now();
            let st = self.lock();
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
                return Ok(());
            }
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
                let header = self.header();
                self.conn
                    .send(&header, &MavMessage::COMMAND_LONG(cmd.clone()))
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

    fn header(&self) -> MavHeader {
        header(&self.opts)
    }

    /// Stop the threads after a final neutral MANUAL_CONTROL.
    pub fn close(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        self.set_command(Command::Neutral);
        self.shared.stop.store(true, Ordering::SeqCst);
        self.shared.changed.notify_all();
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

impl Drop for Link {
    fn drop(&mut self) {
        self.shutdown();
    }
}

fn lock(shared: &Shared) -> MutexGuard<'_, State> {
    // A panic while holding the lock cannot leave the state half-updated in a way that matters more
    // than losing the link, so recover it rather than propagate.
    shared
        .state
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

fn wait<'a>(shared: &'a Shared, guard: MutexGuard<'a, State>, d: Duration) -> MutexGuard<'a, State> {
    match shared.changed.wait_timeout(guard, d) {
        Ok((g, _)) => g,
        Err(poisoned) => poisoned.into_inner().0,
    }
}

fn header(opts: &Options) -> MavHeader {
    MavHeader {
        system_id: u32::from(opts.system_id),
        component_id: opts.component_id,
        sequence: 0,
    }
}
