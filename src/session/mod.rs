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

/// Why a session could not be built or could not step. The causes are boxed: they are large, and a step
/// returns this on its hot path.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    #[error("loading the model bundle {}: {source}", dir.display())]
    Bundle { dir: PathBuf, source: Box<BundleError> },
    #[error("building the engine for {}: {source}", dir.display())]
    EngineBuild { dir: PathBuf, source: Box<EngineError> },
    #[error(transparent)]
    Engine(Box<EngineError>),
    #[error(transparent)]
    DecisionFile(Box<DecisionFileError>),
    #[error(transparent)]
    Mission(Box<fsm::ConfigError>),
    #[error(transparent)]
    Config(Box<ConfigError>),
    #[error(transparent)]
    Chain(Box<ChainError>),
    #[error(transparent)]
    Link(Box<LinkError>),
}

macro_rules! boxed_from {
    ($($variant:ident($t:ty)),*) => {$(
        impl From<$t> for SessionError {
            fn from(e: $t) -> SessionError {
                SessionError::$variant(Box::new(e))
            }
        }
    )*};
}

boxed_from!(
    Engine(EngineError),
    DecisionFile(DecisionFileError),
    Mission(fsm::ConfigError),
    Config(ConfigError),
    Chain(ChainError),
    Link(LinkError)
);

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

#[cfg(test)]
mod tests {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};

    use super::*;
    use crate::decision_file::DecisionFile;
    use crate::keypoints::Layout;

    /// An integrator's vehicle: always alive and armed, remembers what it was handed.
    #[derive(Default)]
    struct Recorder {
        got: Vec<Command>,
    }

    impl Vehicle for Recorder {
        fn status(&self) -> VehicleStatus {
            VehicleStatus {
                armed: true,
                mode: Some(crate::ardusub::Mode::AltHold.number()),
                link_alive: true,
                overridden: false,
            }
        }
        fn command(&mut self, command: Command) -> Command {
            self.got.push(command);
            command
        }
    }

    fn session<V: Vehicle>(vehicle: V) -> Session<V> {
        let plan =
            DecisionFile::parse(r#"{"t": 0.0, "gesture": "NONE", "confidence": 0.9}"#, "plan").unwrap();
        let mission = Mission::new(MissionConfig::default()).unwrap();
        Session::new(mission, Box::new(FileSource::new(plan, "plan")), vehicle)
    }

    #[test]
    fn a_step_reports_decision_state_and_command_and_hands_the_command_over() {
        let mut s = session(Recorder::default());
        let frame = Frame::empty(Layout::Holistic);
        let idle = s.step(0.0, Input::Frame(&frame)).unwrap();
        assert_eq!((idle.state, idle.command), ("Idle", Command::Neutral));
        assert_eq!(idle.diver, Some(None));
        s.operator(Operator::Start);
        let step = s.step(0.1, Input::Frame(&frame)).unwrap();
        assert_eq!(step.operator, vec![Operator::Start]);
        assert_eq!(
            step.decision.as_ref().map(|d| d.gesture),
            Some(crate::Gesture::None)
        );
        // Search once the mission has ticked with the start; it turns once the rate limit lets the thrust
        // grow (on ticks).
        let steps: Vec<Step> = (2..8)
            .map(|i| s.step(f64::from(i) * 0.1, Input::Frame(&frame)).unwrap())
            .collect();
        let turning = steps.last().unwrap();
        assert_eq!(turning.state, "Search");
        assert!(
            steps.iter().chain([&step]).any(|s| !s.log.is_empty()),
            "the transition is in a step's log"
        );
        assert!(
            matches!(turning.command, Command::Wrench { .. }),
            "{:?}",
            turning.command
        );
        assert_eq!(s.vehicle().got.len(), 8);
        assert_eq!(s.vehicle().got.last(), Some(&turning.command));
        // An idle step hands no diver view over.
        assert_eq!(s.step(0.2, Input::Idle).unwrap().diver, None);
    }

    struct Flag(AtomicBool);

    impl Interlock for Flag {
        fn stopped(&self) -> bool {
            self.0.load(Ordering::SeqCst)
        }
    }

    #[test]
    fn once_the_interlock_stops_the_vehicle_gets_only_neutral() {
        let flag = Arc::new(Flag(AtomicBool::new(false)));
        let vehicle = DryRunVehicle::new(true, Default::default()).with_interlock(flag.clone());
        let mut s = session(vehicle);
        let frame = Frame::empty(Layout::Holistic);
        s.operator(Operator::Start);
        let moving = (0..6)
            .map(|i| s.step(f64::from(i) * 0.1, Input::Frame(&frame)).unwrap())
            .last()
            .unwrap();
        assert!(matches!(moving.sent, Command::Wrench { .. }), "{moving:?}");
        flag.0.store(true, Ordering::SeqCst);
        let stopped = s.step(0.6, Input::Frame(&frame)).unwrap();
        assert!(matches!(stopped.command, Command::Wrench { .. }));
        assert_eq!(stopped.sent, Command::Neutral);
        assert_eq!(s.vehicle().last(), Command::Neutral);
        assert_eq!(s.shut_down().unwrap(), Shutdown { disarmed: true });
        assert_eq!(s.shut_down().unwrap(), Shutdown { disarmed: false }, "once");
    }
}
