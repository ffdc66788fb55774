//! The link itself: one socket of its own, a sender thread and a receiver thread.
//!
//! This file holds the [`Link`] handle and the state the threads share; `address` parses and opens the
//! socket, `transport` frames and moves the bytes, `inbound` decides what received bytes to believe,
//! `engagement` what the link asked of the vehicle, `commands` arming and modes, `sender` and `receiver`
//! are the two threads.

mod address;
mod commands;
mod engagement;
pub mod inbound;
mod receiver;
mod sender;
mod transport;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use diverlink_fsm::{Command, VehicleStatus};
use mavlink::SigningData;
use mavlink::dialects::ardupilotmega::{MavCmd, MavResult};

use self::address::{Kind, open, parse_address};
use self::engagement::Engagement;
use self::inbound::Inbound;
use self::receiver::recv_loop;
use self::sender::send_loop;
use self::transport::Wire;
use super::params::{ParamsState, VehicleParams};
use super::signing::SigningKey;
use super::{Battery, ControlMap, LinkError, LinkStats, LinkStatus, ManualControl, Options};

/// How long the receiver blocks before checking for shutdown.
const RECV_POLL: Duration = Duration::from_millis(100);
/// Commands still unconfirmed are sent again this often.
const COMMAND_RESEND: Duration = Duration::from_secs(1);

/// A connection to an ArduSub vehicle as its ground control station.
///
/// Dropping the link (or calling [`Link::close`]) sends a final neutral MANUAL_CONTROL and stops both
/// threads. A vehicle the link armed and has not disarmed is sent a disarm first (best effort, up to a
/// second): whatever went wrong between arming and the end, the vehicle is not left armed by us.
pub struct Link {
    shared: Arc<Shared>,
    opts: Options,
    address: String,
    threads: Vec<JoinHandle<()>>,
}

struct Shared {
    wire: Wire,
    state: Mutex<State>,
    /// Notified on every vehicle HEARTBEAT, COMMAND_ACK and PARAM_VALUE.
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
    first_heartbeat: Option<Instant>,
    last_heartbeat: Option<Instant>,
    armed: bool,
    mode: Option<u32>,
    system_status: Option<u8>,
    battery: Option<Battery>,
    last_sent: Option<ManualControl>,
    acks: Vec<Ack>,
    engagement: Engagement,
    params: VehicleParams,
    /// Disarms sent since the vehicle last spoke (after link loss).
    loss_disarms: u32,
    stats: LinkStats,
}

impl State {
    fn new(now: Instant) -> State {
        State {
            command: Command::Neutral,
            command_at: now,
            first_heartbeat: None,
            last_heartbeat: None,
            armed: false,
            mode: None,
            system_status: None,
            battery: None,
            last_sent: None,
            acks: Vec::new(),
            engagement: Engagement::default(),
            params: VehicleParams::default(),
            loss_disarms: 0,
            stats: LinkStats::default(),
        }
    }

    fn alive(&self, now: Instant, timeout: Duration) -> bool {
        self.last_heartbeat
            .is_some_and(|t| now.saturating_duration_since(t) < timeout)
    }

    /// The stick map with the vehicle's throttle parameters as read so far.
    fn control_map(&self, opts: &Options) -> ControlMap {
        ControlMap {
            vehicle: self.params.throttle(),
            ..opts.control
        }
    }

    /// Give up on unanswered parameters `timeout` after the first HEARTBEAT.
    fn settle_params(&mut self, now: Instant, timeout: Duration) {
        if !self.params.settled()
            && self
                .first_heartbeat
                .is_some_and(|t| now.saturating_duration_since(t) >= timeout)
        {
            self.params.state = ParamsState::TimedOut;
        }
    }
}

impl Link {
    /// Open `address` (`udpin:0.0.0.0:14550`, `udpout:192.168.2.1:14550`, `tcpout:127.0.0.1:5777`) and start
    /// the sender and receiver threads. Returns at once; see [`Link::wait_for_vehicle`].
    pub fn connect(address: &str, opts: Options) -> Result<Link, LinkError> {
        opts.validate()?;
        let (kind, addr) = parse_address(address)?;
        let key = opts
            .signing_key
            .as_deref()
            .map(SigningKey::from_file)
            .transpose()?;
        let transport = open(address, kind, addr)?;
        let signing = key
            .as_ref()
            .map(|k| SigningData::from_config(k.config(opts.signing_link_id, opts.accept_unsigned)));
        let wire = Wire::new(transport, signing);
        // udpout and tcpout know the vehicle's address; udpin learns it from the vehicle's HEARTBEAT.
        let peer = if kind == Kind::UdpIn { None } else { wire.peer() };
        let inbound = Inbound::new(&opts, key.as_ref(), peer);
        let shared = Arc::new(Shared {
            wire,
            state: Mutex::new(State::new(Instant::now())),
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
            let (shared, opts) = (shared.clone(), opts.clone());
            spawn("mavlink-send", Box::new(move || send_loop(&shared, &opts)))?
        };
        let receiver = {
            let (inner, opts) = (shared.clone(), opts.clone());
            match spawn(
                "mavlink-recv",
                Box::new(move || recv_loop(&inner, &opts, inbound)),
            ) {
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

    /// The stick map the sender uses: `options().control` with the vehicle's throttle parameters (as read
    /// so far; ArduSub's defaults for the rest).
    pub fn control_map(&self) -> ControlMap {
        self.lock().control_map(&self.opts)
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
            peer: self.shared.wire.peer(),
            commanded_mode: st.engagement.mode,
            overridden: st.engagement.overridden,
            params: st.params,
            throttle: st.params.throttle(),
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

    /// Block until the vehicle's throttle parameters are all read, or `param_timeout` after its first
    /// HEARTBEAT has passed (the rest are then ArduSub's defaults). Returns at once if no vehicle was seen.
    pub fn wait_for_params(&self) -> VehicleParams {
        let mut st = self.lock();
        loop {
            let now = Instant::now();
            st.settle_params(now, self.opts.param_timeout);
            let Some(first) = st.first_heartbeat else {
                return st.params;
            };
            if st.params.settled() {
                return st.params;
            }
            let until = first + self.opts.param_timeout;
            st = wait(&self.shared, st, until.saturating_duration_since(now));
        }
    }

    /// Stop the threads after a final neutral MANUAL_CONTROL (and a disarm if the link armed the vehicle).
    pub fn close(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        if self.threads.is_empty() {
            return;
        }
        self.set_command(Command::Neutral);
        if self.lock().engagement.we_armed() {
            // Let one neutral go out before the disarm, as an orderly stop would.
            std::thread::sleep(self.opts.control_period() + Duration::from_millis(20));
            self.disarm_unconfirmed(CLOSE_DISARM_SENDS);
        }
        self.shared.stop.store(true, Ordering::SeqCst);
        self.shared.changed.notify_all();
        self.shared.wire.shutdown();
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// Disarms sent on close, 0.3 s apart, while the vehicle does not show disarmed.
const CLOSE_DISARM_SENDS: u32 = 3;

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

fn header(opts: &Options) -> mavlink::MavHeader {
    mavlink::MavHeader {
        system_id: u32::from(opts.system_id),
        component_id: opts.component_id,
        sequence: 0,
    }
}
