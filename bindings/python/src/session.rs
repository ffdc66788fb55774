//! `diverlink.Session`: the library's control session (engine -> mission -> vehicle) against a MAVLink
//! vehicle address, stepped from Python with numpy frames.

use std::path::PathBuf;
use std::time::Duration;

use diverlink::ardusub::{Link, Mode};
use diverlink::config::{Config, Deployment, LinkConfig};
use diverlink::fsm::{MissionConfig, Operator};
use diverlink::session::{self, Input, LinkVehicle, Step};
use pyo3::prelude::*;
use serde_json::json;

use crate::frame::{read_values, to_frame};
use crate::{ConfigError, FrameError, SessionError, message};

/// A value the closure handed to `Python::detach` may carry although its type is not `Send`.
///
/// SAFETY of the `Send` impl: `detach` runs the closure on the calling thread, synchronously, so the
/// value never changes threads; `Session` is `unsendable`, so pyo3 never lets another thread touch it.
/// (`Session` is not `Send` only because its decision source is a `Box<dyn DecisionSource>`; the one
/// built here is the engine, which is.)
struct SameThread<T>(T);
unsafe impl<T> Send for SameThread<T> {}

/// The control session against a vehicle: every step feeds a frame to the engine and the diver's view
/// to the mission, and hands the mission's command to the vehicle over MAVLink.
#[pyclass(unsendable, module = "diverlink")]
pub struct Session {
    inner: session::Session<LinkVehicle>,
}

fn session_err(e: impl std::error::Error) -> PyErr {
    SessionError::new_err(message(&e))
}

/// The step as a dict: plain values, with the commands and log entries in the library's JSON form.
fn step_value(step: &Step) -> serde_json::Value {
    json!({
        "t": step.t,
        "state": step.state,
        "decision": step.decision.as_ref().map(|d| json!({
            "t": d.t,
            "gesture": d.gesture.name(),
            "confidence": d.confidence,
            "fired": d.fired,
            "stalled": d.stalled,
        })),
        "diver_seen": step.diver.as_ref().map(Option::is_some),
        "command": step.command,
        "sent": step.sent,
        "sticks": step.sticks,
        "operator": step.operator,
        "log": step.log,
        "vehicle": step.vehicle,
    })
}

#[pymethods]
impl Session {
    /// Connect to the vehicle at `address` (default: the deployment's `link.address`), wait for its
    /// heartbeat, arm (per `link.arm` unless `arm` is given) and set `mode`, then load the engine.
    /// `deployment`: a deployment TOML ([engine] [mission] [link]); without it the bundle's engine
    /// config, the built-in mission and the default link settings. Raises ConfigError, SessionError.
    #[new]
    #[pyo3(signature = (address=None, deployment=None, bundle=None, mode="ALT_HOLD", arm=None, wait_s=None))]
    fn new(
        py: Python<'_>,
        address: Option<String>,
        deployment: Option<PathBuf>,
        bundle: Option<PathBuf>,
        mode: &str,
        arm: Option<bool>,
        wait_s: Option<f64>,
    ) -> PyResult<Session> {
        let Deployment {
            engine,
            mission,
            mut link,
        } = match &deployment {
            Some(p) => Deployment::from_file(p).map_err(|e| ConfigError::new_err(message(&e)))?,
            None => Deployment {
                engine: Config::for_engine(None, bundle.as_deref())
                    .map_err(|e| ConfigError::new_err(message(&e)))?,
                mission: MissionConfig::default(),
                link: LinkConfig::default(),
            },
        };
        if let Some(a) = address {
            link.address = a;
        }
        let options = link.options().map_err(|e| ConfigError::new_err(message(&e)))?;
        let mode: Mode = mode.parse().map_err(|e| ConfigError::new_err(message(&e)))?;
        let wait = wait_s.unwrap_or(link.wait_heartbeat_s);
        if !(0.0..=3600.0).contains(&wait) {
            return Err(ConfigError::new_err(format!(
                "wait_s must be between 0 and 3600 seconds, got {wait}"
            )));
        }
        let wait = Duration::from_secs_f64(wait);
        let arm = arm.unwrap_or(link.arm);
        let built = py.detach(move || -> Result<_, PyErr> {
            let link = Link::connect(&link.address, options).map_err(session_err)?;
            let mut vehicle = LinkVehicle::new(link);
            vehicle.wait_for_vehicle(wait).map_err(session_err)?;
            vehicle.engage(mode, arm).map_err(session_err)?;
            let inner = session::Session::with_engine(bundle.as_deref(), engine, mission, vehicle)
                .map_err(session_err)?;
            Ok(SameThread(inner))
        })?;
        Ok(Session { inner: built.0 })
    }

    /// Operator input for the next step: start the mission (it leaves Idle once its inputs are live).
    fn start(&mut self) {
        self.inner.operator(Operator::Start);
    }

    /// Operator input for the next step: stop and hold whatever the mission is doing.
    fn abort(&mut self) {
        self.inner.operator(Operator::Abort);
    }

    /// One control step at `t` seconds with a frame (as `Engine.push`), or without one (None: the live
    /// source is late; the engine reports a stall once it is late for long enough). Returns what the
    /// step did as a dict: t, state, decision, diver_seen, command, sent, sticks, operator, log, vehicle.
    #[pyo3(signature = (t, frame=None, presence=None))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        t: f64,
        frame: Option<&Bound<'py, PyAny>>,
        presence: Option<[bool; 3]>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let mut values = Vec::new();
        let frame = match frame {
            Some(f) => {
                read_values(f, &mut values)?;
                Some(to_frame(&mut values, presence).map_err(FrameError::new_err)?)
            }
            None => None,
        };
        let inner = SameThread(&mut self.inner);
        let json = py.detach(move || {
            let inner = inner;
            let input = frame.as_ref().map_or(Input::Idle, Input::Frame);
            inner
                .0
                .step(t, input)
                .map(|s| step_value(&s).to_string())
                .map_err(session_err)
        })?;
        py.import("json")?.call_method1("loads", (json,))
    }

    /// A step after the last frame: the mission hears that no diver is seen.
    fn end<'py>(&mut self, py: Python<'py>, t: f64) -> PyResult<Bound<'py, PyAny>> {
        let step = self.inner.step(t, Input::Ended).map_err(session_err)?;
        py.import("json")?
            .call_method1("loads", (step_value(&step).to_string(),))
    }

    /// Leave the vehicle safe: neutral, then disarm if this session armed it. Returns whether it
    /// disarmed. (Also done when the session is garbage-collected.)
    fn shut_down(&mut self, py: Python<'_>) -> PyResult<bool> {
        let inner = SameThread(&mut self.inner);
        py.detach(move || {
            let inner = inner;
            inner.0.shut_down().map(|s| s.disarmed).map_err(session_err)
        })
    }

    /// The mission state, e.g. "Idle", "Engaged.Awaiting".
    #[getter]
    fn state(&self) -> &'static str {
        self.inner.mission().state_name()
    }
}
