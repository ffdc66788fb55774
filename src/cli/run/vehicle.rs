//! The far end of the run: the real link, or `--dry-run` printing what would be sent. However the run
//! ends (the source's end, an error, a signal, a panic), the vehicle is left with neutral sticks and, if
//! the run armed it, disarmed.

use std::sync::Arc;
use std::time::{Duration, Instant};

use diverlink::ardusub::manual_control::for_command;
use diverlink::ardusub::{ControlMap, Link, LinkError, LinkStats, LinkStatus, ManualControl, Mode};
use diverlink::fsm::{Command, VehicleStatus};

use super::stop::Stop;

/// How often a wait for the vehicle looks at the stop flag.
const STOP_POLL: Duration = Duration::from_millis(50);

pub struct Vehicle {
    end: End,
    stop: Arc<Stop>,
    /// An arm command may have gone out: disarm on the way out.
    armed_by_us: bool,
    shut_down: bool,
}

enum End {
    /// Shared with the signal thread only so that it can put the sticks to neutral itself.
    Link(Arc<Link>),
    /// No network: commands are printed; the vehicle is taken as alive, in ALT_HOLD, armed unless
    /// `--no-arm`.
    DryRun {
        armed: bool,
        map: ControlMap,
        last: Option<Command>,
    },
}

impl Vehicle {
    pub fn link(link: Link, stop: Arc<Stop>) -> Vehicle {
        let link = Arc::new(link);
        stop.guard(&link);
        Vehicle {
            end: End::Link(link),
            stop,
            armed_by_us: false,
            shut_down: false,
        }
    }

    pub fn dry_run(armed: bool, map: ControlMap, stop: Arc<Stop>) -> Vehicle {
        Vehicle {
            end: End::DryRun {
                armed,
                map,
                last: None,
            },
            stop,
            armed_by_us: armed,
            shut_down: false,
        }
    }

    /// The link, for the start-up (arming, mode); None in a dry run.
    pub fn connection(&self) -> Option<&Link> {
        match &self.end {
            End::Link(l) => Some(l),
            End::DryRun { .. } => None,
        }
    }

    /// Wait up to `timeout` for the vehicle's first HEARTBEAT, giving up early on a signal (`None`).
    pub fn wait_for_vehicle(&self, timeout: Duration) -> Result<Option<LinkStatus>, LinkError> {
        let Some(link) = self.connection() else {
            return Ok(None);
        };
        let start = Instant::now();
        loop {
            if self.stop.requested() {
                return Ok(None);
            }
            let left = timeout.saturating_sub(start.elapsed());
            match link.wait_for_vehicle(left.min(STOP_POLL)) {
                Err(LinkError::NoVehicle { .. }) if !left.is_zero() => {}
                Err(LinkError::NoVehicle { system, .. }) => {
                    return Err(LinkError::NoVehicle {
                        system,
                        waited: timeout,
                    });
                }
                other => return other.map(Some),
            }
        }
    }

    /// Take the vehicle ([`Link::engage_unless`]): arm unless the pilot arms, then set `mode`, noting
    /// first that the vehicle may end up armed, so that an error or a signal during the wait for a
    /// confirmation still disarms on the way out. A signal between the steps stops there (`None`).
    pub fn engage(&mut self, mode: Mode, arm: bool) -> Result<Option<LinkStatus>, LinkError> {
        let End::Link(link) = &self.end else {
            return Ok(None);
        };
        self.armed_by_us |= arm;
        let stop = &self.stop;
        link.engage_unless(mode, arm, || stop.requested())
    }

    pub fn status(&self) -> VehicleStatus {
        match &self.end {
            End::Link(l) => l.status(),
            End::DryRun { armed, .. } => VehicleStatus {
                armed: *armed,
                mode: Some(Mode::AltHold.number()),
                link_alive: true,
                overridden: false,
            },
        }
    }

    pub fn sticks(&self, c: &Command) -> ManualControl {
        let map = match &self.end {
            End::Link(l) => l.control_map(),
            End::DryRun { map, .. } => *map,
        };
        for_command(c, &map)
    }

    /// Hand the command to the sender thread (neutral once a signal has come); in a dry run print it when
    /// it changes.
    pub fn send(&mut self, c: Command, t: f64, state: &str) {
        match &mut self.end {
            End::Link(l) => self.stop.set_command(l, c),
            End::DryRun { map, last, .. } => {
                let c = if self.stop.requested() {
                    Command::Neutral
                } else {
                    c
                };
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
        match &self.end {
            End::Link(l) => Some(l.stats()),
            End::DryRun { .. } => None,
        }
    }

    /// Neutral, then disarm if the run armed (or tried to arm); the link closes when dropped.
    pub fn shut_down(&mut self) -> anyhow::Result<()> {
        if std::mem::replace(&mut self.shut_down, true) {
            return Ok(());
        }
        match &mut self.end {
            End::Link(l) => {
                l.set_command(Command::Neutral);
                // Let the sender put at least one neutral on the wire before disarming.
                std::thread::sleep(l.options().control_period() + Duration::from_millis(20));
                // A vehicle its pilot took over (another mode, disarmed) is theirs: no disarm.
                if self.armed_by_us && l.link_status().overridden.is_none() {
                    l.disarm()?;
                }
                Ok(())
            }
            End::DryRun { armed, .. } => {
                if self.armed_by_us && *armed {
                    println!("disarm (dry run)");
                    *armed = false;
                }
                Ok(())
            }
        }
    }
}

impl Drop for Vehicle {
    /// An early return or a panic between arming and the run's own shut-down still leaves the vehicle
    /// neutral and disarmed.
    fn drop(&mut self) {
        if let Err(e) = self.shut_down() {
            eprintln!("run: shutting down: {e:#}; the vehicle may still be armed");
        }
    }
}
