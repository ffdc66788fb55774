//! The far end of a session: a vehicle behind a trait. [`LinkVehicle`] is a BlueROV2 over the ArduSub
//! link, [`DryRunVehicle`] a stand-in that sends nothing; tests and integrators implement [`Vehicle`] for
//! their own. However a session ends (the source's end, an error, a stop, a panic), a `LinkVehicle` is
//! left with neutral sticks and, if the session armed it, disarmed unless its pilot took it over
//! (docs/ardusub.md, "Fail-safes on our side").

use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::ardusub::manual_control::for_command;
use crate::ardusub::{ControlMap, Link, LinkError, LinkStats, LinkStatus, ManualControl, Mode};
use crate::fsm::{Command, VehicleStatus};

/// How often a wait for the vehicle looks at the interlock.
const STOP_POLL: Duration = Duration::from_millis(50);

/// What a session drives. Called once per step: [`Vehicle::status`] before the mission decides,
/// [`Vehicle::command`] after.
pub trait Vehicle {
    /// What the mission hears about the vehicle this step (armed, mode, link alive, overridden).
    fn status(&self) -> VehicleStatus;
    /// Hand over the mission's command; returns the command actually handed over (neutral once an
    /// [`Interlock`] has stopped the session).
    fn command(&mut self, command: Command) -> Command;
    /// The MANUAL_CONTROL sticks `command` maps to, for logs (None: not a MAVLink vehicle).
    fn sticks(&self, _command: &Command) -> Option<ManualControl> {
        None
    }
    /// Link counters, for the end of a log.
    fn stats(&self) -> Option<LinkStats> {
        None
    }
    /// Leave the vehicle safe: neutral, then release what the session took. Called once more by the
    /// owner's drop where it matters; must be idempotent.
    fn shut_down(&mut self) -> Result<Shutdown, LinkError> {
        self.command(Command::Neutral);
        Ok(Shutdown::default())
    }
}

impl<V: Vehicle + ?Sized> Vehicle for Box<V> {
    fn status(&self) -> VehicleStatus {
        (**self).status()
    }
    fn command(&mut self, command: Command) -> Command {
        (**self).command(command)
    }
    fn sticks(&self, command: &Command) -> Option<ManualControl> {
        (**self).sticks(command)
    }
    fn stats(&self) -> Option<LinkStats> {
        (**self).stats()
    }
    fn shut_down(&mut self) -> Result<Shutdown, LinkError> {
        (**self).shut_down()
    }
}

/// What a shut-down did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Shutdown {
    /// A disarm was sent (and confirmed, for a link) because the session had armed.
    pub disarmed: bool,
}

/// Something outside the session that may stop it at any moment, such as a signal handler on its own
/// thread. Once [`Interlock::stopped`], every command becomes neutral.
pub trait Interlock: Send + Sync {
    fn stopped(&self) -> bool;
    /// Hand `command` to `link` unless stopped (then neutral). An interlock that stops from another
    /// thread overrides this to do both under one lock, so that a step under way when the stop came
    /// cannot undo the neutral the stop put on the link.
    fn set_command(&self, link: &Link, command: Command) {
        link.set_command(if self.stopped() {
            Command::Neutral
        } else {
            command
        });
    }
}

/// No outside stop.
#[derive(Debug, Default)]
pub struct NoInterlock;

impl Interlock for NoInterlock {
    fn stopped(&self) -> bool {
        false
    }
}

/// A BlueROV2 over the ArduSub link ([`Link`]): its sender thread keeps MANUAL_CONTROL flowing at the
/// control rate (neutral on a stale command, docs/ardusub.md).
pub struct LinkVehicle {
    link: Arc<Link>,
    interlock: Arc<dyn Interlock>,
    /// An arm command may have gone out: disarm on the way out.
    armed_by_us: bool,
    shut_down: bool,
}

impl LinkVehicle {
    pub fn new(link: Link) -> LinkVehicle {
        LinkVehicle {
            link: Arc::new(link),
            interlock: Arc::new(NoInterlock),
            armed_by_us: false,
            shut_down: false,
        }
    }

    /// Consult `interlock` on every command and during the waits of [`LinkVehicle::wait_for_vehicle`]
    /// and [`LinkVehicle::engage`].
    pub fn with_interlock(mut self, interlock: Arc<dyn Interlock>) -> LinkVehicle {
        self.interlock = interlock;
        self
    }

    /// The link, shared, so that a signal handler can put its sticks to neutral itself.
    pub fn link(&self) -> &Arc<Link> {
        &self.link
    }

    /// Wait up to `timeout` for the vehicle's first HEARTBEAT, giving up early when the interlock stops
    /// (`None`).
    pub fn wait_for_vehicle(&self, timeout: Duration) -> Result<Option<LinkStatus>, LinkError> {
        let start = Instant::now();
        loop {
            if self.interlock.stopped() {
                return Ok(None);
            }
            let left = timeout.saturating_sub(start.elapsed());
            match self.link.wait_for_vehicle(left.min(STOP_POLL)) {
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

    /// Take the vehicle ([`Link::engage_unless`]): arm unless the pilot arms (`arm` false), then set
    /// `mode`, noting first that the vehicle may end up armed, so that an error or a stop during the wait
    /// for a confirmation still disarms on the way out. A stop between the steps ends there (`None`).
    pub fn engage(&mut self, mode: Mode, arm: bool) -> Result<Option<LinkStatus>, LinkError> {
        self.armed_by_us |= arm;
        let interlock = &self.interlock;
        self.link.engage_unless(mode, arm, || interlock.stopped())
    }
}

impl Vehicle for LinkVehicle {
    fn status(&self) -> VehicleStatus {
        self.link.status()
    }

    fn command(&mut self, command: Command) -> Command {
        let sent = if self.interlock.stopped() {
            Command::Neutral
        } else {
            command
        };
        self.interlock.set_command(&self.link, command);
        sent
    }

    fn sticks(&self, command: &Command) -> Option<ManualControl> {
        Some(for_command(command, &self.link.control_map()))
    }

    fn stats(&self) -> Option<LinkStats> {
        Some(self.link.stats())
    }

    /// Neutral, then disarm if the session armed (or tried to arm), unless the pilot has taken the
    /// vehicle over (another mode, disarmed by them): then it is theirs. The link closes when dropped.
    fn shut_down(&mut self) -> Result<Shutdown, LinkError> {
        if std::mem::replace(&mut self.shut_down, true) {
            return Ok(Shutdown::default());
        }
        self.link.set_command(Command::Neutral);
        // Let the sender put at least one neutral on the wire before disarming.
        std::thread::sleep(self.link.options().control_period() + Duration::from_millis(20));
        if self.armed_by_us && self.link.link_status().overridden.is_none() {
            self.link.disarm()?;
            return Ok(Shutdown { disarmed: true });
        }
        Ok(Shutdown::default())
    }
}

impl Drop for LinkVehicle {
    /// An early return or a panic between arming and the owner's own shut-down still leaves the vehicle
    /// neutral and disarmed.
    fn drop(&mut self) {
        if let Err(e) = self.shut_down() {
            eprintln!("vehicle: shutting down: {e}; the vehicle may still be armed");
        }
    }
}

/// No network: the vehicle is taken as alive, in ALT_HOLD, armed unless the pilot arms; commands are
/// kept, not sent (`diverlink run --dry-run` prints them from the session's steps).
pub struct DryRunVehicle {
    armed: bool,
    armed_by_us: bool,
    map: ControlMap,
    interlock: Arc<dyn Interlock>,
    last: Command,
}

impl DryRunVehicle {
    pub fn new(armed: bool, map: ControlMap) -> DryRunVehicle {
        DryRunVehicle {
            armed,
            armed_by_us: armed,
            map,
            interlock: Arc::new(NoInterlock),
            last: Command::Neutral,
        }
    }

    pub fn with_interlock(mut self, interlock: Arc<dyn Interlock>) -> DryRunVehicle {
        self.interlock = interlock;
        self
    }

    /// The last command handed over.
    pub fn last(&self) -> Command {
        self.last
    }
}

impl Vehicle for DryRunVehicle {
    fn status(&self) -> VehicleStatus {
        VehicleStatus {
            armed: self.armed,
            mode: Some(Mode::AltHold.number()),
            link_alive: true,
            overridden: false,
        }
    }

    fn command(&mut self, command: Command) -> Command {
        self.last = if self.interlock.stopped() {
            Command::Neutral
        } else {
            command
        };
        self.last
    }

    fn sticks(&self, command: &Command) -> Option<ManualControl> {
        Some(for_command(command, &self.map))
    }

    fn shut_down(&mut self) -> Result<Shutdown, LinkError> {
        self.last = Command::Neutral;
        let disarmed = self.armed_by_us && self.armed;
        self.armed = false;
        Ok(Shutdown { disarmed })
    }
}
