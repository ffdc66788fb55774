//! The statig machine itself: states as functions, superstates for the shared handling, all inputs and
//! outputs in the context ([`Ctx`]) that [`crate::Mission`] owns and passes in on every dispatch.
//!
//! ```text
//! top ── Idle, Stopped, Failsafe
//!  └─ active ── Search, LostHold
//!      └─ tracking ── Approach, Following
//!          └─ engaged ── Awaiting, Confirming, Executing
//! ```
//! Guards run before the tick, as their own signals, so that a superstate's rule (link loss, stale stream,
//! lost diver) always takes effect before a leaf's own tick logic.
//!
//! Search, Approach and Following carry their deadline (`until`, mission time) as state-local storage:
//! none of them may last for ever (`search.timeout_s`, `approach.timeout_s`, `follow.max_s`).

use statig::prelude::*;

use crate::behaviour::Behaviour;
use crate::command::{Command, Wrench, axis};
use crate::follow;
use crate::gesture::Gesture;
use crate::inputs::Ctx;

/// What the machine reacts to; [`crate::Mission`] derives these from the public [`crate::Event`]s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Signal {
    /// Periodic tick, `dt` seconds after the previous one.
    Tick {
        dt: f64,
    },
    /// An accepted (persistent, confident) gesture other than STOP.
    Gesture(Gesture),
    /// An accepted STOP.
    Stop,
    Start,
    Abort,
    /// The vehicle link is down or the vehicle status is missing / too old.
    LinkLost,
    /// The vehicle left the mode or armed state the link put it in (its pilot or a vehicle fail-safe).
    VehicleOverride,
    /// The decision stream stalled or went quiet.
    Stale,
    /// No diver box for longer than `follow.give_up_s`.
    DiverLost,
}

/// Why the machine is in Stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopCause {
    /// The diver signalled STOP; `stop.resume_gesture` may lift it.
    Gesture,
    /// The operator aborted; only the operator's Start lifts it.
    Operator,
    /// The search found no diver within `search.timeout_s`; only the operator's Start lifts it.
    SearchTimeout,
}

#[derive(Debug, Default)]
pub struct Machine;

fn go(ctx: &mut Ctx, reason: impl Into<String>, target: State) -> Outcome<State> {
    ctx.reason = reason.into();
    Transition(target)
}

/// Search, with its deadline from now.
fn into_search(ctx: &Ctx) -> State {
    State::search(ctx.now + ctx.cfg.search.timeout_s)
}

/// Approach, with its deadline from now.
fn into_approach(ctx: &Ctx) -> State {
    State::approach(ctx.now + ctx.cfg.approach.timeout_s)
}

/// Start a behaviour that has been accepted (and confirmed where required).
fn start(ctx: &mut Ctx, b: Behaviour, why: String) -> Outcome<State> {
    let now = ctx.now;
    let m = &ctx.cfg.motion;
    match b {
        Behaviour::Ignore => {
            ctx.note(format!("{why}: mapped to ignore"));
            Handled
        }
        Behaviour::Follow => {
            let until = now + ctx.cfg.follow.max_s;
            go(ctx, why, State::following(until))
        }
        Behaviour::Level => {
            let until = now + m.level_s;
            go(ctx, why, State::executing(b, until))
        }
        Behaviour::Approach => {
            let until = now + m.me_timeout_s;
            go(ctx, why, State::executing(b, until))
        }
        _ => match b.timed_motion(m) {
            Some((w, secs)) => {
                ctx.raw = Command::from_wrench(&w);
                go(ctx, why, State::executing(b, now + secs))
            }
            None => Handled,
        },
    }
}

/// The bounding-box controller towards `target`, or, while the diver is briefly out of view, the last
/// yaw alone (to turn back towards where the diver went) with no surge or heave.
fn track_or_coast(ctx: &mut Ctx, target: f64) {
    let w = match ctx.diver() {
        Some(b) => follow::track(&ctx.cfg.follow, &b, target),
        None => {
            let mut w = Wrench::zeros();
            w[axis::YAW] = ctx.last_track[axis::YAW];
            w
        }
    };
    ctx.last_track = w;
    ctx.raw = Command::from_wrench(&w);
}

#[state_machine(
    initial = "State::idle(false)",
    state(derive(Debug, Clone, PartialEq)),
    superstate(derive(Debug)),
    after_transition = "Self::after_transition"
)]
impl Machine {
    // ---- top level: STOP and abort win everywhere ----

    #[superstate]
    fn top(context: &mut Ctx, event: &Signal) -> Outcome<State> {
        match event {
            Signal::Abort => go(context, "operator abort", State::stopped(StopCause::Operator)),
            Signal::Stop => go(context, "STOP gesture", State::stopped(StopCause::Gesture)),
            _ => Handled,
        }
    }

    #[action]
    fn neutral(context: &mut Ctx) {
        context.raw = Command::Neutral;
    }

    #[action]
    fn hold(context: &mut Ctx) {
        context.raw = Command::Hold;
    }

    /// Waiting for the operator; a Start is remembered until the vehicle link and the decision stream
    /// are both live.
    #[state(superstate = "top", entry_action = "neutral")]
    fn idle(pending: &mut bool, context: &mut Ctx, event: &Signal) -> Outcome<State> {
        match event {
            Signal::Start => {
                *pending = true;
                context.note("start requested");
                Handled
            }
            Signal::Abort => {
                *pending = false;
                go(context, "operator abort", State::stopped(StopCause::Operator))
            }
            Signal::Stop => {
                *pending = false;
                context.note("STOP while idle: pending start cancelled");
                Handled
            }
            Signal::Tick { .. } if *pending && context.link_ok() && context.stream_fresh() => {
                let search = into_search(context);
                go(context, "started", search)
            }
            _ => Super,
        }
    }

    #[state(superstate = "top", entry_action = "hold")]
    fn stopped(cause: &mut StopCause, context: &mut Ctx, event: &Signal) -> Outcome<State> {
        match event {
            Signal::Start => go(context, "operator start", State::idle(true)),
            Signal::Stop => Handled,
            Signal::Abort if *cause == StopCause::Gesture => {
                go(context, "operator abort", State::stopped(StopCause::Operator))
            }
            Signal::Abort => Handled,
            Signal::Gesture(g) if *cause == StopCause::Gesture && *g == context.cfg.stop.resume_gesture => {
                if context.diver().is_some() && context.link_ok() && context.stream_fresh() {
                    go(context, format!("{g} after STOP"), State::awaiting())
                } else {
                    context.note(format!(
                        "{g} after STOP ignored: diver not in view or inputs not live"
                    ));
                    Handled
                }
            }
            Signal::Gesture(g) => {
                context.note(format!("{g} ignored while stopped"));
                Handled
            }
            _ => Handled,
        }
    }

    /// Latched: only the operator's Start leaves (through Idle, which waits for live inputs).
    #[state(superstate = "top", entry_action = "neutral")]
    fn failsafe(context: &mut Ctx, event: &Signal) -> Outcome<State> {
        match event {
            Signal::Start => go(context, "operator start", State::idle(true)),
            Signal::Stop | Signal::Abort => {
                context.note("STOP / abort in Failsafe: staying in Failsafe (neutral)");
                Handled
            }
            _ => Handled,
        }
    }

    // ---- active: the vehicle may move; link loss and a stale decision stream end that ----

    #[superstate(superstate = "top")]
    fn active(context: &mut Ctx, event: &Signal) -> Outcome<State> {
        match event {
            Signal::LinkLost => go(context, "vehicle link lost", State::failsafe()),
            Signal::VehicleOverride => go(
                context,
                "the vehicle left the commanded mode or disarmed (pilot or vehicle fail-safe)",
                State::failsafe(),
            ),
            Signal::Stale => go(context, "decision stream stale", State::failsafe()),
            Signal::Gesture(g) => {
                context.note(format!("{g} ignored in this state"));
                Handled
            }
            _ => Super,
        }
    }

    #[action]
    fn enter_search(context: &mut Ctx) {
        let mut w = Wrench::zeros();
        w[axis::YAW] = context.cfg.search.yaw_rate;
        context.raw = Command::from_wrench(&w);
    }

    #[state(superstate = "active", entry_action = "enter_search")]
    fn search(until: &mut f64, context: &mut Ctx, event: &Signal) -> Outcome<State> {
        match event {
            Signal::Tick { .. } => {
                if context.diver().is_some() && context.diver_streak >= context.cfg.search.acquire_count {
                    let approach = into_approach(context);
                    go(context, "diver acquired", approach)
                } else if context.now >= *until {
                    // Turning in place for ever finds nobody and spends the battery: hold for the operator.
                    let why = format!(
                        "no diver found in search.timeout_s ({} s): holding for the operator",
                        context.cfg.search.timeout_s
                    );
                    go(context, why, State::stopped(StopCause::SearchTimeout))
                } else {
                    Self::enter_search(context);
                    Handled
                }
            }
            _ => Super,
        }
    }

    /// The diver was lost: hold for `lost.hold_s`, then search (or resume if the diver reappears).
    #[state(superstate = "active", entry_action = "hold")]
    fn lost_hold(until: &mut f64, context: &mut Ctx, event: &Signal) -> Outcome<State> {
        match event {
            Signal::Tick { .. } if context.diver().is_some() => {
                let approach = into_approach(context);
                go(context, "diver reacquired", approach)
            }
            Signal::Tick { .. } if context.now >= *until => {
                let search = into_search(context);
                go(context, "diver still lost", search)
            }
            Signal::Tick { .. } => {
                context.raw = Command::Hold;
                Handled
            }
            _ => Super,
        }
    }

    // ---- tracking: a diver is being tracked; losing it for too long means hold, then search ----

    #[superstate(superstate = "active")]
    fn tracking(context: &mut Ctx, event: &Signal) -> Outcome<State> {
        match event {
            Signal::DiverLost => {
                let until = context.now + context.cfg.lost.hold_s;
                go(context, "diver lost", State::lost_hold(until))
            }
            _ => Super,
        }
    }

    #[action]
    fn enter_tracking(context: &mut Ctx) {
        context.last_track = Wrench::zeros();
        context.raw = Command::Hold;
    }

    #[state(superstate = "tracking", entry_action = "enter_tracking")]
    fn approach(until: &mut f64, context: &mut Ctx, event: &Signal) -> Outcome<State> {
        match event {
            Signal::Tick { .. } => {
                let engage = context.cfg.approach.engage_size;
                if context
                    .diver()
                    .is_some_and(|b| b.scale.is_some_and(|s| s >= engage))
                {
                    return go(context, "diver in range", State::awaiting());
                }
                if context.now >= *until {
                    // Never in range (no distance cue, or a diver keeping away): stop closing in and hold;
                    // gestures still work from here.
                    let why = format!(
                        "diver not in range within approach.timeout_s ({} s): holding",
                        context.cfg.approach.timeout_s
                    );
                    return go(context, why, State::awaiting());
                }
                let target = context.cfg.follow.target_size;
                track_or_coast(context, target);
                Handled
            }
            _ => Super,
        }
    }

    #[state(superstate = "tracking", entry_action = "enter_tracking")]
    fn following(until: &mut f64, context: &mut Ctx, event: &Signal) -> Outcome<State> {
        match event {
            Signal::Tick { .. } if context.now >= *until => {
                // A follow left running unattended would trail whoever the detector sees next.
                let why = format!(
                    "followed for follow.max_s ({} s): holding until FOLLOW_ME is asked again",
                    context.cfg.follow.max_s
                );
                go(context, why, State::awaiting())
            }
            Signal::Tick { .. } => {
                let target = context.cfg.follow.target_size;
                track_or_coast(context, target);
                Handled
            }
            Signal::Gesture(g) if *g == Gesture::FollowMe || *g == context.cfg.engaged.confirm_gesture => {
                Handled
            }
            Signal::Gesture(g) => go(context, format!("{g} ends following"), State::awaiting()),
            _ => Super,
        }
    }

    // ---- engaged: gesture mode, close to the diver ----

    /// Gesture mode; everything it shares with its substates is handled further up.
    #[superstate(superstate = "tracking")]
    fn engaged() -> Outcome<State> {
        Super
    }

    #[state(superstate = "engaged", entry_action = "hold")]
    fn awaiting(context: &mut Ctx, event: &Signal) -> Outcome<State> {
        match event {
            Signal::Gesture(g) => {
                let b = context.cfg.behaviour(*g);
                if b == Behaviour::Ignore {
                    context.note(format!("{g} has no behaviour"));
                    Handled
                } else if context.cfg.needs_confirmation(b) {
                    let deadline = context.now + context.cfg.engaged.confirm_timeout_s;
                    go(
                        context,
                        format!("{g} -> {b}, awaiting confirmation"),
                        State::confirming(b, deadline),
                    )
                } else {
                    start(context, b, format!("{g} -> {b}"))
                }
            }
            Signal::Tick { .. } => {
                context.raw = Command::Hold;
                Handled
            }
            _ => Super,
        }
    }

    #[state(superstate = "engaged", entry_action = "hold")]
    fn confirming(
        behaviour: &mut Behaviour,
        deadline: &mut f64,
        context: &mut Ctx,
        event: &Signal,
    ) -> Outcome<State> {
        match event {
            Signal::Gesture(g) if *g == context.cfg.engaged.confirm_gesture => {
                start(context, *behaviour, format!("{behaviour} confirmed by {g}"))
            }
            Signal::Gesture(g) => go(
                context,
                format!("{behaviour} cancelled by {g}"),
                State::awaiting(),
            ),
            Signal::Tick { .. } if context.now >= *deadline => go(
                context,
                format!("{behaviour} not confirmed in time"),
                State::awaiting(),
            ),
            Signal::Tick { .. } => Handled,
            _ => Super,
        }
    }

    #[state(superstate = "engaged")]
    fn executing(
        behaviour: &mut Behaviour,
        until: &mut f64,
        context: &mut Ctx,
        event: &Signal,
    ) -> Outcome<State> {
        match event {
            Signal::Tick { .. } => {
                let b = *behaviour;
                let me_size = context.cfg.motion.me_size;
                // Done where the controller's surge enters its dead zone.
                let close = me_size * (1.0 - context.cfg.follow.deadzone_surge);
                let done = b == Behaviour::Approach
                    && context
                        .diver()
                        .is_some_and(|d| d.scale.is_some_and(|s| s >= close));
                if done {
                    return go(context, "reached the diver", State::awaiting());
                }
                if context.now >= *until {
                    return go(context, format!("{b} finished"), State::awaiting());
                }
                match b {
                    Behaviour::Level => context.raw = Command::Hold,
                    Behaviour::Approach => track_or_coast(context, me_size),
                    _ => {
                        let mut w = b
                            .timed_motion(&context.cfg.motion)
                            .map(|(w, _)| w)
                            .unwrap_or_default();
                        if let Some(d) = context.diver() {
                            w[axis::SURGE] = follow::standoff(&context.cfg.follow, d.scale, w[axis::SURGE]);
                        }
                        context.raw = Command::from_wrench(&w);
                    }
                }
                Handled
            }
            Signal::Gesture(g) => {
                context.note(format!("{g} ignored while executing {behaviour}"));
                Handled
            }
            _ => Super,
        }
    }
}

impl Machine {
    fn after_transition(&mut self, source: &State, target: &State, context: &mut Ctx) {
        let reason = std::mem::take(&mut context.reason);
        context.transition(name(source), name(target), reason);
    }
}

/// The name of a state as it appears in logs and in [`crate::Mission::state_name`].
pub fn name(s: &State) -> &'static str {
    match s {
        State::Idle { .. } => "Idle",
        State::Stopped { .. } => "Stopped",
        State::Failsafe {} => "Failsafe",
        State::Search { .. } => "Search",
        State::LostHold { .. } => "LostHold",
        State::Approach { .. } => "Approach",
        State::Following { .. } => "Following",
        State::Awaiting {} => "Engaged.Awaiting",
        State::Confirming { .. } => "Engaged.Confirming",
        State::Executing { .. } => "Engaged.Executing",
    }
}

/// True in the states that may command motion.
pub fn is_active(s: &State) -> bool {
    !matches!(s, State::Idle { .. } | State::Stopped { .. } | State::Failsafe {})
}

/// The behaviour being confirmed or executed, if any.
pub fn behaviour(s: &State) -> Option<Behaviour> {
    match s {
        State::Confirming { behaviour, .. } | State::Executing { behaviour, .. } => Some(*behaviour),
        State::Following { .. } => Some(Behaviour::Follow),
        _ => None,
    }
}
