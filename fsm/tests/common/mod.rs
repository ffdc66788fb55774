//! A test rig that drives a [`Mission`] the way the run loop does: each control period sends the vehicle
//! status, a decision, a diver observation and a tick.
#![allow(dead_code)]

use diverlink_fsm::command::axis;
use diverlink_fsm::{Command, DiverBox, Event, Gesture, Mission, MissionConfig, Operator, VehicleStatus};

pub const DT: f64 = 0.05;

pub const LINK_UP: VehicleStatus = VehicleStatus {
    armed: true,
    mode: Some(2),
    link_alive: true,
    overridden: false,
};

/// A diver straight ahead at engagement distance.
pub fn near() -> DiverBox {
    DiverBox {
        cx: 0.5,
        cy: 0.5,
        w: 0.3,
        h: 0.3,
        scale: Some(0.3),
    }
}

/// A diver straight ahead, far away.
pub fn far() -> DiverBox {
    DiverBox {
        cx: 0.5,
        cy: 0.5,
        w: 0.1,
        h: 0.1,
        scale: Some(0.1),
    }
}

pub struct Rig {
    pub m: Mission,
    pub t: f64,
    /// Every command returned after a tick, with the state it was issued in.
    pub trace: Vec<(f64, &'static str, Command)>,
}

impl Rig {
    pub fn new(cfg: MissionConfig) -> Rig {
        Rig {
            m: Mission::new(cfg).expect("valid config"),
            t: 0.0,
            trace: Vec::new(),
        }
    }

    pub fn send(&mut self, ev: Event) -> Command {
        self.m.handle(&ev);
        self.m.command()
    }

    /// One control period with live link, this decision and this diver observation.
    pub fn step(&mut self, g: Gesture, diver: Option<DiverBox>) -> Command {
        self.send(Event::Vehicle(LINK_UP));
        self.send(Event::Decision {
            gesture: g,
            confidence: 0.9,
            fired: None,
        });
        self.send(Event::Diver(diver));
        self.tick()
    }

    pub fn tick(&mut self) -> Command {
        self.t += DT;
        let c = self.send(Event::Tick { now: self.t });
        self.trace.push((self.t, self.m.state_name(), c));
        c
    }

    /// Repeat [`Rig::step`] for `secs` seconds.
    pub fn hold_for(&mut self, secs: f64, g: Gesture, diver: Option<DiverBox>) -> Command {
        let mut c = self.m.command();
        for _ in 0..(secs / DT).round() as usize {
            c = self.step(g, diver);
        }
        c
    }

    /// Show a gesture for a few periods, then relax (NONE) for one.
    pub fn gesture(&mut self, g: Gesture, diver: Option<DiverBox>) {
        self.hold_for(0.3, g, diver);
        self.step(Gesture::None, diver);
    }

    pub fn started(cfg: MissionConfig) -> Rig {
        let mut r = Rig::new(cfg);
        r.send(Event::Operator(Operator::Start));
        r.step(Gesture::None, None);
        assert_eq!(r.m.state_name(), "Search");
        r
    }

    pub fn engaged(cfg: MissionConfig) -> Rig {
        let mut r = Rig::started(cfg);
        r.hold_for(0.5, Gesture::None, Some(far()));
        assert_eq!(r.m.state_name(), "Approach");
        r.hold_for(0.2, Gesture::None, Some(near()));
        assert_eq!(r.m.state_name(), "Engaged.Awaiting");
        r
    }

    /// Gesture `g` then OKAY, with the diver near.
    pub fn command(&mut self, g: Gesture) {
        self.gesture(g, Some(near()));
        self.gesture(Gesture::Okay, Some(near()));
    }

    pub fn following(cfg: MissionConfig) -> Rig {
        let mut r = Rig::engaged(cfg);
        r.command(Gesture::FollowMe);
        assert_eq!(r.m.state_name(), "Following");
        r
    }
}

pub fn surge(c: &Command) -> f64 {
    c.wrench()[axis::SURGE]
}
