//! `diverlink-fsm`: the DiverLink mission state machine and the commands it issues.
//!
//! This crate has no ML dependencies so that ROV control software can embed the mission logic alone:
//! feed it gesture decisions, diver observations and ticks; read back vehicle commands.
//!
//! ```
//! use diverlink_fsm::{Event, Mission, MissionConfig, Operator, VehicleStatus};
//! let mut m = Mission::new(MissionConfig::default()).unwrap();
//! m.handle(&Event::Vehicle(VehicleStatus { armed: true, mode: Some(2), link_alive: true, overridden: false }));
//! m.handle(&Event::Decision { gesture: diverlink_fsm::Gesture::None, confidence: 0.9, fired: None });
//! m.handle(&Event::Operator(Operator::Start));
//! m.handle(&Event::Tick { now: 0.0 });
//! assert_eq!(m.state_name(), "Search");
//! for entry in m.drain_log() { println!("{entry:?}"); }
//! ```

pub mod behaviour;
pub mod command;
pub mod config;
pub mod event;
pub mod follow;
pub mod gesture;
mod inputs;
pub mod limits;
pub mod log;
mod machine;
pub mod mission;

pub use behaviour::Behaviour;
pub use command::{Command, Wrench};
pub use config::{ConfigError, MissionConfig};
pub use event::{DiverBox, Event, Operator, VehicleStatus};
pub use gesture::{Gesture, Kind};
pub use log::LogEntry;
pub use mission::Mission;
