//! The control session: one type that owns a decision source (the engine, or a decision file), the
//! mission ([`fsm::Mission`]) and a vehicle behind the [`Vehicle`] trait, driven by keypoint frames and a
//! clock. Each [`Session::step`] runs one control step (time, vehicle status, the frame's diver view and
//! decision, operator input, the mission's command to the vehicle) and returns what it did, for logs and
//! overlays. `diverlink run` is parsing, printing and signal handling over it.
//!
//! ```no_run
//! use diverlink::fsm::{Mission, MissionConfig, Operator};
//! use diverlink::session::{DryRunVehicle, FileSource, Input, Session};
//!
//! let source = FileSource::open("decisions.jsonl".as_ref())?;
//! let vehicle = DryRunVehicle::new(true, Default::default());
//! let mut session = Session::new(Mission::new(MissionConfig::default())?, Box::new(source), vehicle);
//! session.operator(Operator::Start);
//! let frame = diverlink::Frame::empty(diverlink::Layout::Holistic);
//! let step = session.step(0.0, Input::Frame(&frame))?;
//! println!("{} {:?}", step.state, step.command);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod source;
mod vehicle;

use std::path::PathBuf;

use crate::Frame;
use crate::ardusub::{LinkError, ManualControl};
use crate::config::{ChainError, Config, ConfigError, check_chain};
use crate::decision_file::DecisionFileError;
use crate::engine::EngineError;
use crate::fsm::{self, Command, DiverBox, Event, LogEntry, Mission, MissionConfig, Operator, VehicleStatus};
use crate::recognisers::BundleError;

pub use source::{Decided, DecisionSource, EngineSource, FileSource};
pub use vehicle::{DryRunVehicle, Interlock, LinkVehicle, NoInterlock, Shutdown, Vehicle};

/// Why a session could not be built or could not step.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    #[error("loading the model bundle {}: {source}", dir.display())]
    Bundle { dir: PathBuf, source: BundleError },
    #[error("building the engine for {}: {source}", dir.display())]
    EngineBuild { dir: PathBuf, source: EngineError },
    #[error(transparent)]
    Engine(#[from] EngineError),
    #[error(transparent)]
    DecisionFile(#[from] DecisionFileError),
    #[error(transparent)]
    Mission(#[from] fsm::ConfigError),
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Chain(#[from] ChainError),
    #[error(transparent)]
    Link(#[from] LinkError),
}

/// What a step is given besides the time.
#[derive(Debug, Clone, Copy)]
pub enum Input<'a> {
    /// A new frame: its diver view goes to the mission, the frame to the decision source.
    Frame(&'a Frame),
    /// A live source has no new frame yet: the diver's last view ages in the mission, and the source
    /// reports a stall once no frame has come for long enough.
    Idle,
    /// The source has ended: the mission hears that no diver is seen, the source is ticked.
    Ended,
}

/// What one step did, for logs and overlays.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// The step's time (seconds on the session's clock).
    pub t: f64,
    /// What the mission heard about the vehicle.
    pub vehicle: VehicleStatus,
    /// The diver view handed to the mission: `Some(view)` on a frame or the end of the source (`None`
    /// inside: no diver), `None` on an idle step (nothing handed over).
    pub diver: Option<Option<DiverBox>>,
    /// The decision of this step, when the source made one.
    pub decision: Option<Decided>,
    /// Operator input applied this step, in order.
    pub operator: Vec<Operator>,
    /// The mission's own log (transitions, notes) since the last step.
    pub log: Vec<LogEntry>,
    /// The mission state after the step.
    pub state: &'static str,
    /// The mission's command.
    pub command: Command,
    /// What the vehicle was handed: the command, or neutral once the vehicle's interlock stopped it.
    pub sent: Command,
    /// The MANUAL_CONTROL sticks of `sent`, for a MAVLink vehicle.
    pub sticks: Option<ManualControl>,
}

/// Decision source, mission and vehicle, stepped together. See the module docs.
pub struct Session<V: Vehicle> {
    mission: Mission,
    source: Box<dyn DecisionSource>,
    vehicle: V,
    operator: Vec<Operator>,
    last_decision: Option<Decided>,
}

impl<V: Vehicle> Session<V> {
    /// A session in the mission's Idle state; it starts on [`Operator::Start`] ([`Session::operator`]).
    pub fn new(mission: Mission, source: Box<dyn DecisionSource>, vehicle: V) -> Session<V> {
        Session {
            mission,
            source,
            vehicle,
            operator: Vec::new(),
            last_decision: None,
        }
    }

    /// A session on `engine`'s config and `mission`'s, refusing a pair that disagrees on STOP
    /// ([`check_chain`]) before the bundle loads. `bundle`: the model bundle (default: the default one).
    pub fn with_engine(
        bundle: Option<&std::path::Path>,
        engine: Config,
        mission: MissionConfig,
        vehicle: V,
    ) -> Result<Session<V>, SessionError> {
        check_chain(&engine, &mission)?;
        let mission = Mission::new(mission)?;
        let source = EngineSource::open(bundle, engine)?;
        Ok(Session::new(mission, Box::new(source), vehicle))
    }

    /// Queue operator input for the next step (applied after the decision, before the command).
    pub fn operator(&mut self, op: Operator) {
        self.operator.push(op);
    }

    /// One control step at time `t`: time and vehicle status, then `input` (the diver view and the
    /// decision), the operator's input, and the mission's command to the vehicle. Times must not go
    /// back; a decision source that fails (a recogniser error) is an error, and the vehicle keeps the
    /// last command only until its own staleness fail-safe (the link sends neutral).
    pub fn step(&mut self, t: f64, input: Input<'_>) -> Result<Step, SessionError> {
        self.mission.handle(&Event::Tick { now: t });
        let vehicle = self.vehicle.status();
        self.mission.handle(&Event::Vehicle(vehicle));
        let (diver, decided) = match input {
            Input::Frame(f) => {
                let view = f.diver_view();
                self.mission.handle(&Event::Diver(view));
                (Some(view), self.source.push(f, t)?)
            }
            Input::Idle => (None, self.source.tick(t)),
            Input::Ended => {
                self.mission.handle(&Event::Diver(None));
                (Some(None), self.source.tick(t))
            }
        };
        if let Some(d) = &decided {
            self.decide(d);
        }
        let operator = std::mem::take(&mut self.operator);
        for op in &operator {
            self.mission.handle(&Event::Operator(*op));
        }
        let log = self.mission.drain_log();
        let command = self.mission.command();
        let sent = self.vehicle.command(command);
        let sticks = self.vehicle.sticks(&sent);
        Ok(Step {
            t,
            vehicle,
            diver,
            decision: decided,
            operator,
            log,
            state: self.mission.state_name(),
            command,
            sent,
            sticks,
        })
    }

    fn decide(&mut self, d: &Decided) {
        let ev = if d.stalled {
            Event::NoDecision
        } else {
            Event::Decision {
                gesture: d.gesture,
                confidence: d.confidence,
                fired: self.source.fires().then_some(d.fired),
            }
        };
        self.mission.handle(&ev);
        self.last_decision = Some(d.clone());
    }

    /// Swap the engine configuration between two steps (live retuning), after checking it and its
    /// agreement with the running mission ([`check_chain`]). On error nothing changes.
    pub fn set_engine_config(&mut self, engine: Config) -> Result<(), SessionError> {
        check_chain(&engine, self.mission.config())?;
        self.source.set_engine_config(engine)?;
        Ok(())
    }

    /// The latest decision (for overlays between decisions).
    pub fn last_decision(&self) -> Option<&Decided> {
        self.last_decision.as_ref()
    }

    pub fn mission(&self) -> &Mission {
        &self.mission
    }

    pub fn source(&self) -> &dyn DecisionSource {
        self.source.as_ref()
    }

    pub fn vehicle(&self) -> &V {
        &self.vehicle
    }

    pub fn vehicle_mut(&mut self) -> &mut V {
        &mut self.vehicle
    }

    /// Leave the vehicle safe ([`Vehicle::shut_down`]); the session may still be read afterwards.
    pub fn shut_down(&mut self) -> Result<Shutdown, LinkError> {
        self.vehicle.shut_down()
    }
}
