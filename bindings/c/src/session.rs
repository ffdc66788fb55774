//! The control session over the C ABI: engine -> mission -> vehicle over MAVLink (the library's
//! `session::Session` on a `LinkVehicle`), stepped with frames.

use std::collections::HashMap;
use std::ffi::{CString, c_char};
use std::time::Duration;

use diverlink::ardusub::{Link, Mode};
use diverlink::config::{Config, Deployment, LinkConfig};
use diverlink::fsm::{Command, MissionConfig, Operator};
use diverlink::session::{self, Input, LinkVehicle};

use crate::{DlGesture, DlStatus, Failure, gesture, guard, invalid, path_arg, read_frame};

/// Opaque session handle: [`dl_session_open`], then [`dl_session_free`] (which leaves the vehicle safe).
pub struct DlSession {
    inner: session::Session<LinkVehicle>,
    values: Vec<f64>,
    /// NUL-terminated copies of the mission's state names, handed out by [`DlStep::state`].
    names: HashMap<&'static str, CString>,
}

/// What the mission asked of the vehicle.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DlCommandKind {
    /// No thrust.
    DlNeutral = 0,
    /// Hold depth and heading.
    DlHold = 1,
    /// Drive with `wrench`.
    DlWrench = 2,
}

/// One control step (see the Rust `session::Step`).
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct DlStep {
    pub t: f64,
    /// The mission state after the step ("Idle", "Engaged.Awaiting", ...), valid while the session lives.
    pub state: *const c_char,
    /// Whether the step made a decision; the next five fields hold it.
    pub decided: bool,
    pub gesture: DlGesture,
    pub confidence: f32,
    pub fired: bool,
    pub stalled: bool,
    /// The mission's command.
    pub command: DlCommandKind,
    /// What the vehicle was handed (neutral once interlocked) and its normalised wrench (x, y, z, roll,
    /// pitch, yaw; zeros unless `DL_WRENCH`).
    pub sent: DlCommandKind,
    pub sent_wrench: [f64; 6],
    /// MANUAL_CONTROL sticks of `sent` (x, y, z, r).
    pub has_sticks: bool,
    pub sticks: [i16; 4],
}

fn kind(c: &Command) -> DlCommandKind {
    match c {
        Command::Neutral => DlCommandKind::DlNeutral,
        Command::Hold => DlCommandKind::DlHold,
        Command::Wrench { .. } => DlCommandKind::DlWrench,
    }
}

fn config_failure(e: impl std::error::Error) -> Failure {
    (DlStatus::DlConfig, e.to_string())
}

fn session_failure(e: impl std::error::Error) -> Failure {
    (DlStatus::DlSession, e.to_string())
}

/// Connect to the vehicle, wait for its heartbeat, arm (per the deployment's `link.arm`) and set
/// ALT_HOLD, then load the engine: a session into `*out`.
///
/// `deployment_path`: a deployment TOML ([engine] [mission] [link]), or NULL for the default bundle's
/// engine config, the built-in mission and the default link. `address`: a MAVLink address
/// ("udpout:HOST:PORT", ...) overriding `link.address`, or NULL. `wait_s` < 0: the deployment's
/// `link.wait_heartbeat_s`.
///
/// # Safety
/// The strings are null or NUL-terminated; `out` points to writable storage.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dl_session_open(
    deployment_path: *const c_char,
    address: *const c_char,
    wait_s: f64,
    out: *mut *mut DlSession,
) -> DlStatus {
    guard(|| {
        if out.is_null() {
            return Err(invalid("out is null"));
        }
        // SAFETY: documented contract of this function.
        let deployment = unsafe { path_arg(deployment_path, "deployment_path")? };
        // SAFETY: as above.
        let address = unsafe { path_arg(address, "address")? };
        let Deployment {
            engine,
            mission,
            mut link,
        } = match &deployment {
            Some(p) => Deployment::from_file(p).map_err(config_failure)?,
            None => Deployment {
                engine: Config::for_engine(None, None).map_err(config_failure)?,
                mission: MissionConfig::default(),
                link: LinkConfig::default(),
            },
        };
        if let Some(a) = address {
            link.address = a.to_string_lossy().into_owned();
        }
        let options = link.options().map_err(config_failure)?;
        let wait = if wait_s >= 0.0 {
            wait_s
        } else {
            link.wait_heartbeat_s
        };
        if !(0.0..=3600.0).contains(&wait) {
            return Err(invalid(&format!(
                "wait_s must be at most 3600 seconds, got {wait}"
            )));
        }
        let link_handle = Link::connect(&link.address, options).map_err(session_failure)?;
        let mut vehicle = LinkVehicle::new(link_handle);
        vehicle
            .wait_for_vehicle(Duration::from_secs_f64(wait))
            .map_err(session_failure)?;
        vehicle.engage(Mode::AltHold, link.arm).map_err(session_failure)?;
        let inner = session::Session::with_engine(None, engine, mission, vehicle).map_err(session_failure)?;
        let handle = Box::new(DlSession {
            inner,
            values: Vec::new(),
            names: HashMap::new(),
        });
        // SAFETY: `out` is non-null and writable.
        unsafe { *out = Box::into_raw(handle) };
        Ok(())
    })
}

/// Operator Start (applied in the next step): the mission leaves Idle once its inputs are live.
///
/// # Safety
/// `session` is null or a live handle.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dl_session_start(session: *mut DlSession) {
    // SAFETY: documented contract of this function.
    if let Some(s) = unsafe { session.as_mut() } {
        s.inner.operator(Operator::Start);
    }
}

/// One control step at `t` seconds. `values` NULL: no new frame (the live source is late); otherwise a
/// frame as for [`crate::dl_engine_push`]. Fills `*out` with what the step did.
///
/// # Safety
/// `session` is a live handle; `values` is null or points to `len` floats; `presence` is null or points
/// to 3 bools; `out` points to writable storage.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dl_session_step(
    session: *mut DlSession,
    values: *const f32,
    len: usize,
    presence: *const bool,
    t: f64,
    out: *mut DlStep,
) -> DlStatus {
    guard(|| {
        if session.is_null() || out.is_null() {
            return Err(invalid("session and out must not be null"));
        }
        // SAFETY: documented contract of this function.
        let s = unsafe { &mut *session };
        let frame = if values.is_null() {
            None
        } else {
            // SAFETY: as above.
            Some(unsafe { read_frame(&mut s.values, values, len, presence)? })
        };
        let step = s
            .inner
            .step(t, frame.as_ref().map_or(Input::Idle, Input::Frame))
            .map_err(session_failure)?;
        let state = s
            .names
            .entry(step.state)
            .or_insert_with(|| CString::new(step.state).unwrap_or_default())
            .as_ptr();
        let d = step.decision.as_ref();
        let sticks = step.sticks.map(|m| [m.x, m.y, m.z, m.r]);
        let sent_wrench = match step.sent {
            Command::Wrench { wrench } => wrench,
            _ => [0.0; 6],
        };
        // SAFETY: `out` is non-null and writable.
        unsafe {
            *out = DlStep {
                t: step.t,
                state,
                decided: d.is_some(),
                gesture: gesture(d.map_or(diverlink::Gesture::None, |d| d.gesture)),
                confidence: d.map_or(0.0, |d| d.confidence),
                fired: d.is_some_and(|d| d.fired),
                stalled: d.is_some_and(|d| d.stalled),
                command: kind(&step.command),
                sent: kind(&step.sent),
                sent_wrench,
                has_sticks: sticks.is_some(),
                sticks: sticks.unwrap_or_default(),
            }
        };
        Ok(())
    })
}

/// Leave the vehicle safe: neutral, then disarm if the session armed it; `*disarmed` (if not NULL) says
/// whether it disarmed. The handle stays valid (free it with [`dl_session_free`]).
///
/// # Safety
/// `session` is a live handle; `disarmed` is null or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dl_session_shut_down(session: *mut DlSession, disarmed: *mut bool) -> DlStatus {
    guard(|| {
        // SAFETY: documented contract of this function.
        let s = unsafe { session.as_mut() }.ok_or_else(|| invalid("session is null"))?;
        let done = s.inner.shut_down().map_err(session_failure)?;
        // SAFETY: as above.
        if let Some(d) = unsafe { disarmed.as_mut() } {
            *d = done.disarmed;
        }
        Ok(())
    })
}

/// Free a session (shutting the vehicle down first, as [`dl_session_shut_down`]); NULL is ignored.
///
/// # Safety
/// `session` is null or a handle from `dl_session_open` not freed yet.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dl_session_free(session: *mut DlSession) {
    if !session.is_null() {
        // SAFETY: the handle came from Box::into_raw in dl_session_open and is freed once; dropping
        // the LinkVehicle shuts the vehicle down.
        drop(unsafe { Box::from_raw(session) });
    }
}
