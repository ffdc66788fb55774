//! Closed loop: the mission drives a simulated vehicle (first-order response to the wrench, planar
//! kinematics plus depth) after a simulated diver who swims away, seen through a pinhole camera model
//! that turns the diver's relative position into a bounding box and, while her pose is detected, her
//! apparent size (the distance cue).

mod common;

use common::{DT, LINK_UP};
use diverlink_fsm::command::axis;
use diverlink_fsm::{Command, DiverBox, Event, Gesture, Mission, MissionConfig, Operator};

/// Speed (m/s, rad/s) at full command on each axis, and the time constant of the response.
const SURGE_MAX: f64 = 1.0;
const SWAY_MAX: f64 = 0.8;
const HEAVE_MAX: f64 = 0.5;
const YAW_MAX: f64 = 1.0;
const TAU: f64 = 0.6;

/// Camera: normalised focal length (about 64 degrees across) and the diver's apparent size (m), so the
/// box size is `DIVER_SIZE / distance`: 0.30 at 2.0 m, 0.40 (the default stand-off) at 1.5 m.
const FOCAL: f64 = 0.8;
const DIVER_SIZE: f64 = 0.6;
/// Apparent size (m) of the diver's two hands held in front of the chest: all a hands-only detection
/// spans when the pose detector has lost the diver.
const HANDS_SIZE: f64 = 0.15;

#[derive(Debug, Clone, Copy, Default)]
struct Vehicle {
    /// North, east, up (m) and heading (rad, clockwise from north).
    x: f64,
    y: f64,
    z: f64,
    psi: f64,
    /// Body-frame velocities: forward, right, up, yaw rate.
    u: f64,
    v: f64,
    w: f64,
    r: f64,
}

impl Vehicle {
    fn step(&mut self, c: &Command, dt: f64) {
        let f = c.wrench();
        let a = dt / TAU;
        self.u += a * (SURGE_MAX * f[axis::SURGE] - self.u);
        self.v += a * (SWAY_MAX * f[axis::SWAY] - self.v);
        self.w += a * (HEAVE_MAX * f[axis::HEAVE] - self.w);
        self.r += a * (YAW_MAX * f[axis::YAW] - self.r);
        let (s, co) = self.psi.sin_cos();
        self.x += (self.u * co - self.v * s) * dt;
        self.y += (self.u * s + self.v * co) * dt;
        self.z += self.w * dt;
        self.psi += self.r * dt;
    }

    /// The diver at (north, east, up) as the camera sees it: `None` when outside the field of view.
    fn camera(&self, diver: [f64; 3], pose: bool) -> Option<DiverBox> {
        let (dx, dy, dz) = (diver[0] - self.x, diver[1] - self.y, diver[2] - self.z);
        let (s, c) = self.psi.sin_cos();
        let ahead = dx * c + dy * s;
        let right = -dx * s + dy * c;
        if ahead < 0.3 {
            return None;
        }
        let cx = 0.5 + FOCAL * right / ahead;
        let cy = 0.5 - FOCAL * dz / ahead;
        // With the pose in view its proportions give the distance; the hands alone give none.
        let size = (if pose { DIVER_SIZE } else { HANDS_SIZE } / ahead).min(1.0);
        ((0.0..=1.0).contains(&cx) && (0.0..=1.0).contains(&cy)).then_some(DiverBox {
            cx,
            cy,
            w: size,
            h: size,
            scale: pose.then_some(DIVER_SIZE / ahead),
        })
    }

    fn distance(&self, diver: [f64; 3]) -> f64 {
        ((diver[0] - self.x).powi(2) + (diver[1] - self.y).powi(2) + (diver[2] - self.z).powi(2)).sqrt()
    }
}

struct Sim {
    m: Mission,
    veh: Vehicle,
    diver: [f64; 3],
    /// Whether the pose detector sees the diver (otherwise only her hands are detected).
    pose: bool,
    t: f64,
    /// Gestures the diver shows: (from, to, gesture) in sim time.
    script: Vec<(f64, f64, Gesture)>,
    log: Vec<Sample>,
}

#[derive(Debug, Clone, Copy)]
struct Sample {
    t: f64,
    state: &'static str,
    distance: f64,
    /// The observation's distance cue.
    scale: Option<f64>,
    surge: f64,
    yaw: f64,
}

impl Sim {
    fn new(cfg: MissionConfig, diver: [f64; 3]) -> Sim {
        let mut m = Mission::new(cfg).unwrap();
        m.handle(&Event::Operator(Operator::Start));
        Sim {
            m,
            veh: Vehicle::default(),
            diver,
            pose: true,
            t: 0.0,
            script: Vec::new(),
            log: Vec::new(),
        }
    }

    fn gesture_at(&self, t: f64) -> Gesture {
        self.script
            .iter()
            .find(|(a, b, _)| (*a..*b).contains(&t))
            .map_or(Gesture::None, |s| s.2)
    }

    /// One 20 Hz control period; the diver moves with `diver_vel` (m/s).
    fn step(&mut self, diver_vel: [f64; 3]) {
        let seen = self.veh.camera(self.diver, self.pose);
        let g = self.gesture_at(self.t);
        self.m.handle(&Event::Vehicle(LINK_UP));
        self.m.handle(&Event::Decision {
            gesture: g,
            confidence: 0.9,
            fired: None,
        });
        self.m.handle(&Event::Diver(seen));
        self.m.handle(&Event::Tick { now: self.t });
        let c = self.m.command();
        self.log.push(Sample {
            t: self.t,
            state: self.m.state_name(),
            distance: self.veh.distance(self.diver),
            scale: seen.and_then(|b| b.scale),
            surge: c.wrench()[axis::SURGE],
            yaw: c.wrench()[axis::YAW],
        });
        self.veh.step(&c, DT);
        for (p, v) in self.diver.iter_mut().zip(diver_vel) {
            *p += v * DT;
        }
        self.t += DT;
    }

    fn run(&mut self, secs: f64, diver_vel: [f64; 3]) {
        for _ in 0..(secs / DT).round() as usize {
            self.step(diver_vel);
        }
    }

    /// Search, approach and engage a diver standing off to one side, then FOLLOW_ME + OKAY.
    fn reach_following(&mut self) {
        while self.m.state_name() != "Engaged.Awaiting" {
            assert!(self.t < 60.0, "never engaged: {}", self.m.state_name());
            self.step([0.0; 3]);
        }
        let t = self.t;
        self.script = vec![
            (t + 0.5, t + 1.0, Gesture::FollowMe),
            (t + 1.3, t + 1.8, Gesture::Okay),
        ];
        self.run(2.5, [0.0; 3]);
        assert_eq!(self.m.state_name(), "Following");
    }
}

fn standoff_distance(cfg: &MissionConfig) -> f64 {
    DIVER_SIZE / cfg.follow.standoff_size
}

#[test]
fn follows_a_diver_who_swims_away_and_keeps_the_standoff() {
    follow_scenario(MissionConfig::default());
}

#[test]
fn keeps_the_standoff_with_aggressive_gains() {
    // Fast surge response and a high gain overshoot the target distance: the stand-off must still hold.
    let mut cfg = MissionConfig::default();
    cfg.follow.kp_surge = 8.0;
    cfg.limits.rate.surge = 5.0;
    follow_scenario(cfg);
}

fn follow_scenario(cfg: MissionConfig) {
    let target = DIVER_SIZE / cfg.follow.target_size;
    let standoff = standoff_distance(&cfg);
    // The diver starts 4 m away, 50 degrees to the right: outside the field of view.
    let mut sim = Sim::new(
        cfg,
        [
            4.0 * 50f64.to_radians().cos(),
            4.0 * 50f64.to_radians().sin(),
            0.0,
        ],
    );
    sim.reach_following();
    let states: Vec<_> = sim.log.iter().map(|s| s.state).collect();
    for s in [
        "Search",
        "Approach",
        "Engaged.Awaiting",
        "Engaged.Confirming",
        "Following",
    ] {
        assert!(states.contains(&s), "never in {s}");
    }
    let start = sim.diver;
    // Swim away at 0.3 m/s, veering right and rising slowly, for 30 s; then stop for 20 s.
    let heading = 80f64.to_radians();
    sim.run(30.0, [0.3 * heading.cos(), 0.3 * heading.sin(), 0.03]);
    let swum = ((sim.diver[0] - start[0]).powi(2) + (sim.diver[1] - start[1]).powi(2)).sqrt();
    assert!(swum > 8.5, "the diver swam {swum} m");
    let moving_max = sim
        .log
        .iter()
        .rev()
        .take(200)
        .map(|s| s.distance)
        .fold(0.0, f64::max);
    assert!(
        moving_max < 3.5,
        "fell behind: {moving_max} m while the diver swam"
    );
    sim.run(20.0, [0.0; 3]);

    assert_eq!(sim.m.state_name(), "Following");
    let following: Vec<_> = sim.log.iter().filter(|s| s.state == "Following").collect();
    let closest = following.iter().map(|s| s.distance).fold(f64::INFINITY, f64::min);
    assert!(
        closest >= standoff,
        "closed to {closest} m, inside the {standoff} m stand-off"
    );
    let settled = sim.log.last().unwrap().distance;
    eprintln!(
        "follow: closest {closest:.3} m (stand-off {standoff:.3}), max while swimming {moving_max:.3} m, \
         settled {settled:.3} m (target {target:.3}), diver swam {swum:.2} m"
    );
    assert!(
        (settled - target).abs() < 0.3,
        "settled at {settled} m, target {target} m"
    );
    // The whole run, not just Following: never forward with the box at or past the stand-off size.
    let standoff_size = sim.m.config().follow.standoff_size;
    for s in &sim.log {
        if s.scale.is_some_and(|z| z >= standoff_size) {
            assert!(s.surge <= 0.0, "{s:?}");
        }
    }
}

#[test]
fn backs_off_from_a_diver_who_comes_closer_only_as_configured() {
    for backoff in [0.0, 0.2] {
        let mut cfg = MissionConfig::default();
        cfg.follow.max_backoff = backoff;
        let standoff_size = cfg.follow.standoff_size;
        let mut sim = Sim::new(cfg, [3.0, 0.0, 0.0]);
        sim.reach_following();
        let before = sim.veh;
        // The diver swims straight at the vehicle for 4 s (from about 2.1 m to 0.9 m if it stood still).
        let toward = [-(sim.diver[0] - sim.veh.x), -(sim.diver[1] - sim.veh.y)];
        let n = (toward[0].powi(2) + toward[1].powi(2)).sqrt();
        sim.run(4.0, [0.3 * toward[0] / n, 0.3 * toward[1] / n, 0.0]);
        let tail = &sim.log[sim.log.len() - 80..];
        for s in tail {
            if s.scale.is_some_and(|z| z >= standoff_size) {
                assert!(s.surge <= 0.0, "forward inside the stand-off: {s:?}");
            }
            assert!(
                s.surge >= -backoff - 1e-12,
                "backed off harder than {backoff}: {s:?}"
            );
        }
        let moved = (sim.veh.x - before.x) * before.psi.cos() + (sim.veh.y - before.y) * before.psi.sin();
        let closest = tail.iter().map(|s| s.distance).fold(f64::INFINITY, f64::min);
        eprintln!("back-off {backoff}: vehicle moved {moved:.3} m along its heading, closest {closest:.3} m");
        if backoff > 0.0 {
            assert!(moved < -0.3, "did not back off: {moved} m");
        } else {
            assert!(moved.abs() < 0.1, "moved {moved} m with back-off disabled");
        }
    }
}

#[test]
fn stop_halts_the_following_vehicle() {
    let mut sim = Sim::new(MissionConfig::default(), [3.0, 0.0, 0.0]);
    sim.reach_following();
    let t = sim.t;
    sim.script.push((t, t + 0.3, Gesture::Stop));
    sim.run(3.0, [0.3, 0.0, 0.0]);
    let after: Vec<_> = sim.log.iter().filter(|s| s.t >= t).collect();
    assert!(
        after.iter().all(|s| s.state == "Stopped" && s.surge == 0.0),
        "{:?}",
        after.first()
    );
    assert!(sim.veh.u.abs() < 0.05, "still moving at {} m/s", sim.veh.u);
}

#[test]
fn losing_the_pose_inside_the_standoff_never_closes_in() {
    let mut sim = Sim::new(MissionConfig::default(), [3.0, 0.0, 0.0]);
    sim.reach_following();
    // The diver comes to 1.2 m, inside the 1.5 m stand-off, straight ahead.
    let (s, c) = sim.veh.psi.sin_cos();
    sim.diver = [sim.veh.x + 1.2 * c, sim.veh.y + 1.2 * s, sim.veh.z];
    sim.run(1.0, [0.0; 3]);
    let lost_at = sim.log.len();
    let start = sim.veh.distance(sim.diver);
    // The pose detector loses her; only her hands (a small box) are still detected while she drifts
    // to the vehicle's right.
    sim.pose = false;
    sim.run(5.0, [-0.1 * s, 0.1 * c, 0.0]);
    let after = &sim.log[lost_at..];
    for s in after {
        assert!(s.surge <= 0.0, "closed in with the pose lost: {s:?}");
        assert!(
            s.distance >= start - 1e-3,
            "moved towards the diver: {s:?} (from {start:.3} m)"
        );
    }
    assert!(after.iter().all(|s| s.state == "Following"), "{:?}", after.last());
    // Centring still works on the hands alone: the vehicle turns right after her.
    assert!(
        after.iter().any(|s| s.yaw > 0.0),
        "never turned towards the diver"
    );
}
