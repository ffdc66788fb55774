//! A scripted mission: search, approach, engage, ASCEND + OKAY, FOLLOW_ME + OKAY, STOP.
//!
//! `cargo run -p diverlink-fsm --example walkthrough` prints the transitions and, once a second, the
//! command; `-- --print-config` prints the default mission config as TOML instead.

use diverlink_fsm::{DiverBox, Event, Gesture, LogEntry, Mission, MissionConfig, Operator, VehicleStatus};

fn main() {
    let cfg = MissionConfig::default();
    if std::env::args().any(|a| a == "--print-config") {
        print!("{}", cfg.to_toml_string());
        return;
    }
    let mut mission = Mission::new(cfg).expect("the default config is valid");
    let link = VehicleStatus {
        armed: true,
        mode: Some(2),
        link_alive: true,
        overridden: false,
    };
    // (from, to) seconds of each gesture the diver shows; the diver is far until 3 s, then close.
    let script = [
        (6.0, 6.4, Gesture::Ascend),
        (6.8, 7.2, Gesture::Okay),
        (12.0, 12.4, Gesture::FollowMe),
        (12.8, 13.2, Gesture::Okay),
        (17.0, 17.3, Gesture::Stop),
    ];
    mission.handle(&Event::Operator(Operator::Start));
    let dt = 0.05;
    for i in 0..400 {
        let t = i as f64 * dt;
        let gesture = script
            .iter()
            .find(|(a, b, _)| (*a..*b).contains(&t))
            .map_or(Gesture::None, |s| s.2);
        let size = if t < 1.0 {
            0.0
        } else if t < 3.0 {
            0.15
        } else {
            0.3
        };
        let diver = (size > 0.0).then_some(DiverBox {
            cx: 0.55,
            cy: 0.5,
            w: size,
            h: size,
            scale: Some(size),
        });
        for ev in [
            Event::Vehicle(link),
            Event::Decision {
                gesture,
                confidence: 0.9,
                fired: None,
            },
            Event::Diver(diver),
            Event::Tick { now: t },
        ] {
            mission.handle(&ev);
        }
        for entry in mission.drain_log() {
            match entry {
                LogEntry::Transition { t, from, to, reason } => {
                    println!("{t:6.2}s  {from} -> {to}  ({reason})")
                }
                LogEntry::Note { t, state, message } => println!("{t:6.2}s  [{state}] {message}"),
            }
        }
        if i % 20 == 0 {
            println!("{t:6.2}s  {:<20} {:?}", mission.state_name(), mission.command());
        }
    }
}
