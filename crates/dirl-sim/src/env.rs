//! One car's episode: reset (at the start line or a random point, optionally perturbed),
//! step (clip the action, run the drivetrain and the physics substeps, compute sensors,
//! reward, termination), laps and lap times.

use std::sync::Arc;

use glam::{Quat, Vec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::car::{CarSpec, Drivetrain};
use crate::error::{Result, SimError};
use crate::expert::{ExpertParams, ExpertPlan};
use crate::physics::{CarWorld, ChassisState, Placement, TrackShapes, WheelControls, WHEELS};
use crate::reward::{reward, RewardInput, RewardKind, RewardParams};
use crate::sensors::{default_range_finder_angles, wrap_angle, Sensors, MAX_RANGE, RANGE_FINDERS};
use crate::track::{Track, TrackLocation};

/// Where episodes start.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StartMode {
    /// On the start line, on the axis, facing along the track.
    Line,
    /// At a uniformly random distance along the track.
    Random,
}

/// Default [`EnvConfig::stall_time`] (s): long enough for any start from a standstill.
pub const DEFAULT_STALL_TIME: f64 = 2.0;
/// Default [`EnvConfig::stall_speed_kmh`].
pub const DEFAULT_STALL_SPEED_KMH: f64 = 5.0;

/// Everything that is the same for every car of a batch.
#[derive(Clone, Debug)]
pub struct EnvConfig {
    pub track: Arc<Track>,
    pub shapes: Arc<TrackShapes>,
    pub car: CarSpec,
    pub reward: RewardKind,
    pub reward_params: RewardParams,
    pub expert: Arc<ExpertPlan>,
    /// Episodes are truncated after this many control steps.
    pub max_steps: u32,
    /// Physics steps per control step.
    pub substeps: u32,
    /// Control step (s): 0.02, as TORCS's SCR server.
    pub control_dt: f64,
    /// Control steps each action is held for (frame skip): one [`Env::step`] runs this many
    /// control steps with the same action, returns the sum of their rewards and the state
    /// after the last, and stops early when one of them ends the episode. 1: every 20 ms.
    /// Larger values make one action matter more to a learner's critic (the effect of a 20 ms
    /// action on the return is tiny), and with images one frame is rendered per action.
    pub action_repeat: u32,
    pub start: StartMode,
    /// Random start perturbation in [0, 1]: lateral offset up to `0.6 * perturb` of the half
    /// width and heading error up to `0.35 * perturb` rad.
    pub perturb: f64,
    /// Forward speed at the start of an episode (km/h).
    pub start_speed_kmh: f64,
    /// Range-finder angles (rad, clockwise from the car's heading, as SCR).
    pub range_finder_angles: [f64; RANGE_FINDERS],
    /// An episode ends as a failure (terminated, with the fail penalty) once the car has made
    /// less than `stall_speed_kmh` of progress along the track (`speedX cos(angle)`) for this
    /// many consecutive seconds; 0 never ends one so. Without it, stopping is a safe haven
    /// for RL: zero reward for ever and no end (gym_torcs ends such episodes too).
    pub stall_time: f64,
    /// See `stall_time` (km/h).
    pub stall_speed_kmh: f64,
}

impl std::fmt::Debug for TrackShapes {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("TrackShapes")
    }
}

impl EnvConfig {
    /// The defaults for `track`: reward eq7, 20 ms control steps with 4 physics substeps,
    /// episodes of at most 10,000 steps, start on the line, a stall (under 5 km/h of progress
    /// for 2 s) ends an episode.
    pub fn new(track: Track) -> Self {
        let shapes = Arc::new(TrackShapes::build(&track));
        let expert = Arc::new(ExpertPlan::new(&track, ExpertParams::default()));
        let mut angles = [0.0; RANGE_FINDERS];
        for (a, d) in angles.iter_mut().zip(default_range_finder_angles()) {
            *a = d.to_radians();
        }
        EnvConfig {
            track: Arc::new(track),
            shapes,
            car: CarSpec::default(),
            reward: RewardKind::Eq7,
            reward_params: RewardParams::default(),
            expert,
            max_steps: 10_000,
            substeps: 4,
            control_dt: 0.02,
            action_repeat: 1,
            start: StartMode::Line,
            perturb: 0.0,
            start_speed_kmh: 0.0,
            range_finder_angles: angles,
            stall_time: DEFAULT_STALL_TIME,
            stall_speed_kmh: DEFAULT_STALL_SPEED_KMH,
        }
    }

    /// The same settings on another track: its collision shapes and the expert's speed plan
    /// (same expert parameters) are built for it.
    pub fn with_track(&self, track: Track) -> EnvConfig {
        EnvConfig {
            shapes: Arc::new(TrackShapes::build(&track)),
            expert: Arc::new(ExpertPlan::new(&track, self.expert.params)),
            track: Arc::new(track),
            ..self.clone()
        }
    }

    /// Replaces the expert (its speed plan is recomputed for the track).
    pub fn set_expert(&mut self, params: ExpertParams) {
        self.expert = Arc::new(ExpertPlan::new(&self.track, params));
    }

    /// Checks the numbers a user may set.
    pub fn validate(&self) -> Result<()> {
        if self.substeps == 0 || self.substeps > 100 {
            return Err(SimError::invalid(format!("substeps must be in 1..=100, got {}", self.substeps)));
        }
        if self.action_repeat == 0 || self.action_repeat > 100 {
            return Err(SimError::invalid(format!("action_repeat must be in 1..=100, got {}", self.action_repeat)));
        }
        if self.max_steps == 0 {
            return Err(SimError::invalid("max_steps must be at least 1"));
        }
        if !(0.0..=1.0).contains(&self.perturb) {
            return Err(SimError::invalid(format!("perturb must be in [0, 1], got {}", self.perturb)));
        }
        if !(0.0..=300.0).contains(&self.start_speed_kmh) {
            return Err(SimError::invalid(format!("start_speed must be in [0, 300] km/h, got {}", self.start_speed_kmh)));
        }
        if !(self.stall_time.is_finite() && (0.0..=3600.0).contains(&self.stall_time)) {
            return Err(SimError::invalid(format!("stall_time must be in [0, 3600] s, got {}", self.stall_time)));
        }
        if !(self.stall_speed_kmh.is_finite() && (0.0..=100.0).contains(&self.stall_speed_kmh)) {
            return Err(SimError::invalid(format!("stall_speed must be in [0, 100] km/h, got {}", self.stall_speed_kmh)));
        }
        for a in self.range_finder_angles {
            if !(-std::f64::consts::PI - 1e-9..=std::f64::consts::PI + 1e-9).contains(&a) {
                return Err(SimError::invalid(format!("range-finder angle {} deg is out of -180..180", a.to_degrees())));
            }
        }
        Ok(())
    }
}

/// The per-step information of an episode.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EnvInfo {
    /// Laps completed in this episode (distance raced / track length, rounded down).
    pub lap: u32,
    /// Time of the last completed lap (s; 0 before the first).
    pub lap_time: f64,
    pub dist_raced: f64,
    pub crashed: bool,
    pub off_track: bool,
    pub backwards: bool,
    /// Under `stall_speed_kmh` of progress for `stall_time` (see [`EnvConfig::stall_time`]).
    pub stalled: bool,
    /// Control steps (20 ms each, whatever the action repeat) since the reset.
    pub steps: u32,
    /// Consecutive control steps so far under the stall speed.
    pub slow_steps: u32,
}

/// What one step returns besides the observation.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepOutcome {
    pub reward: f64,
    pub terminated: bool,
    pub truncated: bool,
}

/// One car on its track.
pub struct Env {
    cfg: Arc<EnvConfig>,
    world: CarWorld,
    drivetrain: Drivetrain,
    rng: ChaCha8Rng,
    location: TrackLocation,
    sensors: Sensors,
    info: EnvInfo,
    time: f64,
    lap_start_time: f64,
    prev_wheel_rotations: [f64; WHEELS],
}

impl Env {
    pub fn new(cfg: Arc<EnvConfig>, seed: u64) -> Self {
        let placement = Placement { position: [0.0, 0.0, 1.0], yaw: 0.0, roll: 0.0, pitch: 0.0, speed: 0.0 };
        let world = CarWorld::new(&cfg.shapes, &cfg.car, &placement, cfg.control_dt / cfg.substeps as f64);
        let location = cfg.track.locate(0.0, 0.0, 0.0, None);
        let mut env = Env {
            cfg,
            world,
            drivetrain: Drivetrain::default(),
            rng: ChaCha8Rng::seed_from_u64(seed),
            location,
            sensors: Sensors::default(),
            info: EnvInfo::default(),
            time: 0.0,
            lap_start_time: 0.0,
            prev_wheel_rotations: [0.0; WHEELS],
        };
        env.reset(Some(seed));
        env
    }

    pub fn config(&self) -> &Arc<EnvConfig> {
        &self.cfg
    }

    /// Moves the car to another configuration (another track, for a multi-track batch) and
    /// starts a new episode there (`seed` as in [`Env::reset`]).
    pub fn set_config(&mut self, cfg: Arc<EnvConfig>, seed: Option<u64>) {
        self.cfg = cfg;
        self.reset(seed);
    }

    /// Starts a new episode; `seed` re-seeds this car's random generator.
    pub fn reset(&mut self, seed: Option<u64>) {
        if let Some(seed) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(seed);
        }
        let cfg = self.cfg.clone();
        let track = &cfg.track;
        let s0 = match cfg.start {
            StartMode::Line => 0.0,
            StartMode::Random => self.rng.random_range(0.0..track.length()),
        };
        let (lat_u, yaw_u): (f64, f64) = (self.rng.random_range(-1.0..=1.0), self.rng.random_range(-1.0..=1.0));
        let lateral = lat_u * cfg.perturb * 0.6 * track.width() / 2.0;
        let yaw_error = yaw_u * cfg.perturb * 0.35;
        self.place(s0, lateral, yaw_error, cfg.start_speed_kmh / 3.6);
    }

    /// Puts the car at distance `s` along the track, `lateral` metres left of the axis, with
    /// heading `yaw_error` rad left of the track's direction and forward speed `speed` (m/s),
    /// and starts a new episode there. Public so that tools (and tests) can set up states.
    pub fn place(&mut self, s: f64, lateral: f64, yaw_error: f64, speed: f64) {
        let cfg = self.cfg.clone();
        let track = &cfg.track;
        let p = track.pose_at(s);
        let (nx, ny) = (-p.heading.sin(), p.heading.cos());
        let slope = (track.pose_at(s + 1.0).z - track.pose_at(s - 1.0).z) / 2.0;
        let (x, y) = (p.x + nx * lateral, p.y + ny * lateral);
        let z = p.z + lateral * p.bank.tan() + cfg.car.cog_height / p.bank.cos();
        let placement = Placement {
            position: [x, y, z],
            yaw: p.heading + yaw_error,
            roll: p.bank,
            pitch: -slope.atan(),
            speed,
        };
        self.world = CarWorld::new(&cfg.shapes, &cfg.car, &placement, cfg.control_dt / cfg.substeps as f64);
        self.drivetrain = Drivetrain::default();
        self.location = track.locate(x, y, z, None);
        self.info = EnvInfo::default();
        self.time = 0.0;
        self.lap_start_time = 0.0;
        self.prev_wheel_rotations = self.world.wheel_rotations();
        self.sensors = Sensors::default();
        self.update_sensors(false, [0.0; WHEELS]);
    }

    /// Applies `action` = (steer, throttle, brake), each clipped to its range ([-1, 1],
    /// [0, 1], [0, 1]), for `action_repeat` control steps (fewer if the episode ends first);
    /// the reward is their sum. Non-finite values must be rejected by the caller.
    pub fn step(&mut self, action: [f32; 3]) -> StepOutcome {
        self.step_with_gear(action, None)
    }

    /// [`Env::step`] with the gear chosen by the driver (-1 reverse, 0 neutral, 1..=6) instead
    /// of the automatic gearbox, as SCR clients do.
    pub fn step_with_gear(&mut self, action: [f32; 3], gear: Option<i32>) -> StepOutcome {
        let mut total = StepOutcome::default();
        for _ in 0..self.cfg.action_repeat {
            let o = self.control_step(action, gear);
            total = StepOutcome { reward: total.reward + o.reward, terminated: o.terminated, truncated: o.truncated };
            if o.terminated || o.truncated {
                break;
            }
        }
        total
    }

    /// One control step (`control_dt`, `substeps` physics steps) with `action`.
    fn control_step(&mut self, action: [f32; 3], gear: Option<i32>) -> StepOutcome {
        let cfg = self.cfg.clone();
        let car = &cfg.car;
        let steer = (action[0] as f64).clamp(-1.0, 1.0);
        let throttle = (action[1] as f64).clamp(0.0, 1.0);
        let brake = (action[2] as f64).clamp(0.0, 1.0);
        let grip = self.wheel_grip();
        let dt = cfg.control_dt / cfg.substeps as f64;
        let mut wall_contact = false;
        for _ in 0..cfg.substeps {
            let vx = self.world.chassis().local_velocity().x as f64;
            let demand = self.drivetrain.update(car, vx / car.wheel_radius, throttle, brake, gear, dt);
            let controls = WheelControls {
                steer_angle: steer * car.steer_lock,
                drive_force_per_rear_wheel: demand.drive_force_per_rear_wheel,
                brake_force_front: demand.brake_force_front,
                brake_force_rear: demand.brake_force_rear,
                grip,
            };
            wall_contact |= self.world.step(car, &controls);
        }
        self.time += cfg.control_dt;
        self.info.steps += 1;
        let rotations = self.world.wheel_rotations();
        let mut spin = [0.0; WHEELS];
        for i in 0..WHEELS {
            spin[i] = (rotations[i] - self.prev_wheel_rotations[i]) / cfg.control_dt;
        }
        self.prev_wheel_rotations = rotations;

        let previous_s = self.location.s;
        let state = self.world.chassis();
        let finite = state.position.is_finite() && state.linvel.is_finite();
        if finite {
            let pos = state.position;
            self.location = cfg.track.locate(pos.x as f64, pos.y as f64, pos.z as f64, Some(self.location.station));
        }
        let len = cfg.track.length();
        let mut ds = self.location.s - previous_s;
        if ds > len / 2.0 {
            ds -= len;
        } else if ds < -len / 2.0 {
            ds += len;
        }
        self.info.dist_raced += ds;
        let laps = (self.info.dist_raced / len).floor().max(0.0) as u32;
        if laps > self.info.lap {
            self.info.lap = laps;
            self.info.lap_time = self.time - self.lap_start_time;
            self.lap_start_time = self.time;
        }
        self.update_sensors(wall_contact, spin);

        let upright = (state.rotation * Vec3::Z).z > 0.3;
        self.info.crashed = wall_contact || !upright || !finite;
        self.info.off_track = self.sensors.track_pos.abs() > 1.0;
        self.info.backwards = self.sensors.angle.cos() < 0.0;
        let progress_kmh = self.sensors.speed_x * self.sensors.angle.cos();
        self.info.slow_steps = if progress_kmh < cfg.stall_speed_kmh { self.info.slow_steps + 1 } else { 0 };
        self.info.stalled = cfg.stall_time > 0.0 && self.info.slow_steps as f64 * cfg.control_dt >= cfg.stall_time - 1e-9;
        let failed = self.info.crashed || self.info.off_track || self.info.stalled;
        let terminated = failed || self.info.backwards;
        let truncated = !terminated && self.info.steps >= cfg.max_steps;
        let r = reward(
            cfg.reward,
            &cfg.reward_params,
            &RewardInput {
                vx: self.sensors.speed_x,
                angle: self.sensors.angle,
                track_pos: self.sensors.track_pos,
                d1: self.sensors.d1,
                failed,
            },
        );
        StepOutcome { reward: if r.is_finite() { r } else { cfg.reward_params.fail_penalty }, terminated, truncated }
    }

    /// Friction coefficient under each wheel: the tyre's on the road, less on the run-off.
    fn wheel_grip(&self) -> [f64; WHEELS] {
        let cfg = &self.cfg;
        let p = cfg.track.pose_at(self.location.s);
        let (sn, c) = p.heading.sin_cos();
        let half = cfg.track.width() / 2.0;
        let mut grip = [cfg.car.tyre_mu; WHEELS];
        for (g, w) in grip.iter_mut().zip(self.world.wheel_contact_points()) {
            let lateral = -(w.x as f64 - p.x) * sn + (w.y as f64 - p.y) * c;
            if lateral.abs() > half {
                *g *= cfg.car.grass_grip;
            }
        }
        grip
    }

    fn update_sensors(&mut self, wall_contact: bool, wheel_spin: [f64; WHEELS]) {
        let cfg = &self.cfg;
        let track = &cfg.track;
        let state = self.world.chassis();
        let v = state.local_velocity();
        let yaw = state.yaw();
        let loc = self.location;
        let s = &mut self.sensors;
        s.angle = wrap_angle(loc.heading - yaw);
        s.track_pos = loc.lateral / (track.width() / 2.0);
        s.speed_x = v.x as f64 * 3.6;
        s.speed_y = v.y as f64 * 3.6;
        s.speed_z = v.z as f64 * 3.6;
        if s.track_pos.abs() > 1.0 {
            s.track = [-1.0; RANGE_FINDERS];
        } else {
            let mut dirs = [0.0; RANGE_FINDERS];
            for (d, a) in dirs.iter_mut().zip(&cfg.range_finder_angles) {
                *d = yaw - a;
            }
            track.range_finders(state.position.x as f64, state.position.y as f64, loc.s, &dirs, MAX_RANGE, &mut s.track);
        }
        s.dist_from_start = loc.s;
        s.dist_raced = self.info.dist_raced;
        s.rpm = self.drivetrain.rpm;
        s.gear = self.drivetrain.gear as f64;
        s.wheel_spin = wheel_spin;
        if wall_contact {
            s.damage += 1.0;
        }
        s.z = state.position.z as f64 - loc.z;
        s.d1 = track.d1(loc.s);
    }

    pub fn sensors(&self) -> &Sensors {
        &self.sensors
    }

    pub fn info(&self) -> &EnvInfo {
        &self.info
    }

    pub fn location(&self) -> &TrackLocation {
        &self.location
    }

    pub fn chassis(&self) -> ChassisState {
        self.world.chassis()
    }

    /// The expert's action for the current state.
    pub fn expert_action(&self) -> [f32; 3] {
        self.cfg.expert.action(&self.cfg.track, &self.cfg.car, &self.location, &self.world.chassis())
    }

    /// The driver's eye: position (world) and orientation of the car (camera looks along +x
    /// of that rotation, +z up). The eye is `eye_ahead` metres ahead of the centre of gravity
    /// and 1.1 m above the ground.
    pub fn camera_pose(&self) -> (Vec3, Quat) {
        let st = self.world.chassis();
        let car = &self.cfg.car;
        let eye = st.position + st.rotation * Vec3::new(car.eye_ahead as f32, 0.0, (1.1 - car.cog_height) as f32);
        (eye, st.rotation)
    }
}
