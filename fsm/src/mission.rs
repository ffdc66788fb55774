//! [`Mission`]: the public face of the state machine. It keeps the inputs, turns events into the machine's
//! signals (gesture acceptance, guards), and passes every command through a final safety gate and the
//! output shaper.

use statig::blocking::InitializedStateMachine;
use statig::prelude::IntoStateMachineExt;

use crate::behaviour::Behaviour;
use crate::command::{Command, axis};
use crate::config::{ConfigError, MissionConfig};
use crate::event::{Event, Operator};
use crate::follow;
use crate::gesture::Gesture;
use crate::inputs::Ctx;
use crate::limits::Shaper;
use crate::log::LogEntry;
use crate::machine::{self, Machine, Signal};

/// Accepts a gesture once it has been decided `persistence` times in a row with enough confidence, then
/// not again until a different gesture (or none) has been decided in between. STOP is the exception: it
/// is accepted on every decision once its run is long enough.
///
/// A decision that carries its source's `fired` verdict bypasses the count for every gesture but STOP:
/// the source's policy has already debounced it, and re-counting its later steps would turn a dip and
/// re-rise within one activation into a second command.
#[derive(Debug, Clone)]
struct Gate {
    current: Gesture,
    count: u32,
    latched: bool,
}

impl Gate {
    fn new() -> Gate {
        Gate {
            current: Gesture::None,
            count: 0,
            latched: false,
        }
    }

    fn reset(&mut self) {
        *self = Gate::new();
    }

    fn feed(
        &mut self,
        g: Gesture,
        confidence: f32,
        fired: Option<bool>,
        cfg: &MissionConfig,
    ) -> Option<Gesture> {
        if let Some(fired) = fired.filter(|_| g != Gesture::Stop && g != Gesture::None) {
            if !confidence.is_finite() {
                self.reset();
                return None;
            }
            // Latched, so that a decision of the same gesture without a verdict cannot fire it again.
            *self = Gate {
                current: g,
                count: 1,
                latched: true,
            };
            return fired.then_some(g);
        }
        let (min, need) = if g == Gesture::Stop {
            (cfg.stop.min_confidence, cfg.stop.persistence)
        } else {
            (cfg.decisions.min_confidence, cfg.decisions.persistence)
        };
        if g == Gesture::None || !confidence.is_finite() || confidence < min {
            self.reset();
            return None;
        }
        if g == self.current {
            self.count = self.count.saturating_add(1);
        } else {
            *self = Gate {
                current: g,
                count: 1,
                latched: false,
            };
        }
        // STOP is level-triggered: a held STOP keeps winning (e.g. over an operator restart); the other
        // gestures fire once per run so that a held gesture does not repeat its behaviour.
        if self.count >= need && (g == Gesture::Stop || !self.latched) {
            self.latched = true;
            Some(g)
        } else {
            None
        }
    }
}

/// The mission: feed it [`Event`]s, read back the [`Command`] the vehicle link must send.
pub struct Mission {
    sm: InitializedStateMachine<Machine>,
    ctx: Ctx,
    gate: Gate,
    shaper: Shaper,
    out: Command,
    last_tick: Option<f64>,
}

impl std::fmt::Debug for Mission {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Mission")
            .field("state", &self.state_name())
            .field("command", &self.out)
            .finish()
    }
}

impl Mission {
    /// A mission in Idle, waiting for [`Operator::Start`]. The config is validated again here.
    pub fn new(cfg: MissionConfig) -> Result<Mission, ConfigError> {
        cfg.validate()?;
        let shaper = Shaper::new(&cfg.limits);
        let mut ctx = Ctx::new(cfg);
        let sm = Machine.uninitialized_state_machine().init_with_context(&mut ctx);
        ctx.state_name = machine::name(sm.state());
        Ok(Mission {
            sm,
            ctx,
            gate: Gate::new(),
            shaper,
            out: Command::Neutral,
            last_tick: None,
        })
    }

    pub fn config(&self) -> &MissionConfig {
        &self.ctx.cfg
    }

    /// Handle one event. The command is recomputed at once, so a STOP takes effect before the next tick
    /// (thrust can drop between ticks but only grows on ticks, under the rate limit).
    pub fn handle(&mut self, ev: &Event) {
        let mut dt = 0.0;
        match ev {
            Event::Tick { now } => {
                let now = *now;
                if !now.is_finite() {
                    self.ctx.note(format!("tick with non-finite time {now} ignored"));
                } else if self.last_tick.is_some_and(|t| now < t) {
                    self.ctx
                        .note(format!("clock went backwards to {now}; tick ignored"));
                } else {
                    dt = self.last_tick.map_or(0.0, |t| now - t);
                    self.last_tick = Some(now);
                    self.ctx.start_clock(now);
                    self.on_tick(dt);
                }
            }
            Event::Decision {
                gesture,
                confidence,
                fired,
            } => {
                // A decision after a silence longer than the timeout starts a fresh count.
                if !self.ctx.stream_fresh() {
                    self.gate.reset();
                }
                self.ctx.decision_t = Some(self.ctx.stamp());
                self.ctx.stalled = false;
                match self.gate.feed(*gesture, *confidence, *fired, &self.ctx.cfg) {
                    Some(Gesture::Stop) => self.dispatch(Signal::Stop),
                    Some(g) => self.dispatch(Signal::Gesture(g)),
                    None => {}
                }
            }
            Event::NoDecision => {
                self.ctx.stalled = true;
                self.gate.reset();
                self.dispatch(Signal::Stale);
            }
            Event::Diver(Some(b)) if b.is_valid() => {
                self.ctx.diver_box = Some(*b);
                self.ctx.diver_t = Some(self.ctx.stamp());
                self.ctx.diver_streak = self.ctx.diver_streak.saturating_add(1);
            }
            Event::Diver(other) => {
                if let Some(b) = other {
                    self.ctx
                        .note(format!("invalid diver box {b:?} treated as no diver"));
                }
                self.ctx.diver_box = None;
                self.ctx.diver_streak = 0;
            }
            Event::Vehicle(s) => {
                self.ctx.vehicle = Some((*s, self.ctx.stamp()));
                if s.overridden {
                    self.dispatch(Signal::VehicleOverride);
                }
                if !s.link_alive {
                    self.dispatch(Signal::LinkLost);
                }
            }
            Event::Operator(Operator::Start) => self.dispatch(Signal::Start),
            Event::Operator(Operator::Abort) => self.dispatch(Signal::Abort),
        }
        self.update_output(dt);
    }

    fn on_tick(&mut self, dt: f64) {
        if self.ctx.vehicle.is_some_and(|(s, _)| s.overridden) {
            self.dispatch(Signal::VehicleOverride);
        }
        if !self.ctx.link_ok() {
            self.dispatch(Signal::LinkLost);
        }
        if !self.ctx.stream_fresh() {
            self.dispatch(Signal::Stale);
        }
        if self.ctx.diver_lost_for() > self.ctx.cfg.follow.give_up_s {
            self.dispatch(Signal::DiverLost);
        }
        self.dispatch(Signal::Tick { dt });
    }

    fn dispatch(&mut self, s: Signal) {
        self.sm.handle_with_context(&s, &mut self.ctx);
    }

    /// The last line of defence, independent of the states' own logic: no motion outside the active
    /// states, neutral whenever an input the mission depends on is stale or missing, and no forward surge
    /// while the latest diver observation is at or inside the stand-off or has no distance cue.
    fn update_output(&mut self, dt: f64) {
        let state = self.sm.state();
        let raw = self.ctx.raw;
        let gated = if !machine::is_active(state) {
            if raw.is_motion() { Command::Neutral } else { raw }
        } else if !self.ctx.stream_fresh() || !self.ctx.link_ok() || !self.ctx.clock_started {
            Command::Neutral
        } else {
            match (raw, self.ctx.diver()) {
                // The newest box may be closer than the one the state last computed with.
                (Command::Wrench { mut wrench }, Some(b)) => {
                    wrench[axis::SURGE] =
                        follow::standoff(&self.ctx.cfg.follow, b.scale, wrench[axis::SURGE]);
                    Command::Wrench { wrench }
                }
                (raw, _) => raw,
            }
        };
        self.out = self.shaper.shape(gated, dt);
    }

    /// What the link must send now.
    pub fn command(&self) -> Command {
        self.out
    }

    /// What the link must send at time `now`: [`Mission::command`], or neutral when the mission has not
    /// been ticked for longer than `inputs.tick_timeout_s` (the mission loop itself has stalled).
    pub fn command_at(&self, now: f64) -> Command {
        match self.last_tick {
            Some(t) if now - t <= self.ctx.cfg.inputs.tick_timeout_s => self.out,
            _ => Command::Neutral,
        }
    }

    /// `Idle`, `Search`, `Approach`, `Engaged.Awaiting`, `Engaged.Confirming`, `Engaged.Executing`,
    /// `Following`, `LostHold`, `Stopped` or `Failsafe`.
    pub fn state_name(&self) -> &'static str {
        machine::name(self.sm.state())
    }

    /// The behaviour being confirmed, executed or followed, if any.
    pub fn behaviour(&self) -> Option<Behaviour> {
        machine::behaviour(self.sm.state())
    }

    /// True in the states that may command motion (not Idle, Stopped or Failsafe).
    pub fn is_active(&self) -> bool {
        machine::is_active(self.sm.state())
    }

    /// Time of the latest tick.
    pub fn now(&self) -> f64 {
        self.ctx.now
    }

    /// Transitions and notes since the previous call, oldest first.
    pub fn drain_log(&mut self) -> Vec<LogEntry> {
        std::mem::take(&mut self.ctx.log)
    }
}
