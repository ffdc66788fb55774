//! The machine's context: the latest inputs with their timestamps, the raw command the current state
//! asks for, and the log being written.

use crate::command::{Command, Wrench};
use crate::config::MissionConfig;
use crate::event::{DiverBox, VehicleStatus};
use crate::log::LogEntry;

/// Timestamp of an input received before the first tick; replaced by the first tick's time.
const BEFORE_CLOCK: f64 = f64::NAN;

pub struct Ctx {
    pub cfg: MissionConfig,
    /// Time of the latest tick (0 before the first).
    pub now: f64,
    pub clock_started: bool,
    /// Time of the latest decision, and whether the engine has since reported a stall.
    pub decision_t: Option<f64>,
    pub stalled: bool,
    /// Latest valid diver box and when it was seen; `None` after a "no diver" observation.
    pub diver_box: Option<DiverBox>,
    pub diver_t: Option<f64>,
    /// Consecutive observations with a diver (0 after a miss).
    pub diver_streak: u32,
    pub vehicle: Option<(VehicleStatus, f64)>,
    /// What the current state asks for, before the safety gate and the shaper.
    pub raw: Command,
    /// The last bounding-box controller output (for coasting through a brief loss of the diver).
    pub last_track: Wrench,
    /// Reason for the transition being made (consumed by `after_transition`).
    pub reason: String,
    pub state_name: &'static str,
    pub log: Vec<LogEntry>,
}

impl Ctx {
    pub fn new(cfg: MissionConfig) -> Ctx {
        Ctx {
            cfg,
            now: 0.0,
            clock_started: false,
            decision_t: None,
            stalled: false,
            diver_box: None,
            diver_t: None,
            diver_streak: 0,
            vehicle: None,
            raw: Command::Neutral,
            last_track: Wrench::zeros(),
            reason: String::new(),
            state_name: "Idle",
            log: Vec::new(),
        }
    }

    /// The time to stamp an input with.
    pub fn stamp(&self) -> f64 {
        if self.clock_started {
            self.now
        } else {
            BEFORE_CLOCK
        }
    }

    /// Advance the clock; the first tick also dates the inputs that arrived before it.
    pub fn start_clock(&mut self, now: f64) {
        self.now = now;
        if !self.clock_started {
            self.clock_started = true;
            for t in [&mut self.decision_t, &mut self.diver_t].into_iter().flatten() {
                if t.is_nan() {
                    *t = now;
                }
            }
            if let Some((_, t)) = &mut self.vehicle
                && t.is_nan()
            {
                *t = now;
            }
        }
    }

    fn age(&self, t: Option<f64>) -> f64 {
        match t {
            Some(t) if t.is_nan() => 0.0,
            Some(t) => self.now - t,
            None => f64::INFINITY,
        }
    }

    /// A decision arrived recently enough and the engine has not reported a stall since.
    pub fn stream_fresh(&self) -> bool {
        !self.stalled && self.age(self.decision_t) <= self.cfg.inputs.decision_timeout_s
    }

    /// The vehicle link is up according to a recent enough vehicle status, and the vehicle is still in
    /// the state the link put it in (not overridden by its pilot or a vehicle fail-safe).
    pub fn link_ok(&self) -> bool {
        match &self.vehicle {
            Some((s, t)) => {
                s.link_alive && !s.overridden && self.age(Some(*t)) <= self.cfg.inputs.vehicle_timeout_s
            }
            None => false,
        }
    }

    /// The diver's box, if seen recently enough.
    pub fn diver(&self) -> Option<DiverBox> {
        self.diver_box
            .filter(|_| self.age(self.diver_t) <= self.cfg.inputs.diver_timeout_s)
    }

    /// Seconds since the diver was last seen (infinite if never).
    pub fn diver_lost_for(&self) -> f64 {
        if self.diver().is_some() {
            0.0
        } else {
            self.age(self.diver_t)
        }
    }

    pub fn note(&mut self, message: impl Into<String>) {
        let t = self.now;
        self.log.push(LogEntry::Note {
            t,
            state: self.state_name,
            message: message.into(),
        });
    }

    pub fn transition(&mut self, from: &'static str, to: &'static str, reason: String) {
        self.state_name = to;
        self.log.push(LogEntry::Transition {
            t: self.now,
            from,
            to,
            reason,
        });
    }
}
