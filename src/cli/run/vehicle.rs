//! The far end of the run: the real link, or `--dry-run` printing what would be sent.

use std::time::Duration;

use diverlink::ardusub::manual_control::for_command;
use diverlink::ardusub::{ControlMap, Link, LinkStats, ManualControl, Mode};
use diverlink::fsm::{Command, VehicleStatus};

pub enum Vehicle {
    Link(Link),
    /// No network: commands are printed; the vehicle is taken as alive, in ALT_HOLD, armed unless
    /// `--no-arm`.
    DryRun {
        armed: bool,
        map: ControlMap,
        last: Option<Command>,
    },
}

impl Vehicle {
    pub fn status(&self) -> VehicleStatus {
        match self {
            Vehicle::Link(l) => l.status(),
            Vehicle::DryRun { armed, .. } => VehicleStatus {
                armed: *armed,
                mode: Some(Mode::AltHold.number()),
                link_alive: true,
                overridden: false,
            },
        }
    }

    pub fn sticks(&self, c: &Command) -> ManualControl {
        let map = match self {
            Vehicle::Link(l) => l.control_map(),
            Vehicle::DryRun { map, .. } => *map,
        };
        for_command(c, &map)
    }

    /// Hand the command to the sender thread; in a dry run print it when it changes.
    pub fn send(&mut self, c: Command, t: f64, state: &str) {
        match self {
            Vehicle::Link(l) => l.set_command(c),
            Vehicle::DryRun { map, last, .. } => {
                if *last != Some(c) {
                    let m = for_command(&c, map);
                    println!(
                        "t={t:8.3} {state:<20} MANUAL_CONTROL x={} y={} z={} r={}  ({})",
                        m.x,
                        m.y,
                        m.z,
                        m.r,
                        serde_json::to_string(&c).unwrap_or_default()
                    );
                    *last = Some(c);
                }
            }
        }
    }

    pub fn stats(&self) -> Option<LinkStats> {
        match self {
            Vehicle::Link(l) => Some(l.stats()),
            Vehicle::DryRun { .. } => None,
        }
    }

    /// Neutral, then disarm when we armed; the link closes when dropped.
    pub fn shut_down(&mut self, disarm: bool) -> anyhow::Result<()> {
        match self {
            Vehicle::Link(l) => {
                l.set_command(Command::Neutral);
                // Let the sender put at least one neutral on the wire before disarming.
                std::thread::sleep(l.options().control_period() + Duration::from_millis(20));
                if disarm {
                    l.disarm()?;
                }
                Ok(())
            }
            Vehicle::DryRun { armed, .. } => {
                if disarm && *armed {
                    println!("disarm (dry run)");
                    *armed = false;
                }
                Ok(())
            }
        }
    }
}
