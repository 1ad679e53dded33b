//! A privileged driver that stands in for the paper's human demonstrator. It reads the true
//! state (where the car is on the track, its heading and speed, the curvature ahead), so it
//! can label any state a learner has driven into, including off-centre and badly angled ones.
//!
//! - Steering: pure pursuit of a point on the centre line `lookahead` metres ahead
//!   (`lookahead = clamp(min_lookahead + lookahead_time * v, min_lookahead, max_lookahead)`):
//!   the front-wheel angle that puts the car on the circle through that point,
//!   `delta = atan(2 L sin(a) / d)` (L wheelbase, a the point's bearing, d its distance).
//! - Speed: a plan computed once per track, `v_allowed(s)`, the highest speed from which the
//!   car can still brake to every curve speed ahead, a curve speed being
//!   `sqrt(lateral_accel * radius)`. It brakes at `brake_decel` times the load on the tyres
//!   where the road bends vertically (`1 + v^2 z'' / g`, at most 1.15): less over a crest and
//!   not at all where the car flies off one, so it slows before a crest or a jump that leads
//!   into a curve, not in the air over it. Throttle and brake follow `v_allowed` a short reaction
//!   time ahead with a proportional law; the speed limit drops when the car is far off the
//!   axis or badly angled, so it recovers before it speeds up.

use crate::car::{CarSpec, GRAVITY};
use crate::physics::ChassisState;
use crate::sensors::wrap_angle;
use crate::track::{CenterPose, Track, TrackLocation};

/// The expert's tuning.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExpertParams {
    /// Lateral acceleration it allows itself in curves (m/s^2).
    pub lateral_accel: f64,
    /// Deceleration it plans with (m/s^2).
    pub brake_decel: f64,
    /// Highest speed it aims for (m/s).
    pub max_speed: f64,
    pub min_lookahead: f64,
    pub max_lookahead: f64,
    /// Lookahead per unit of speed (s).
    pub lookahead_time: f64,
    /// How far ahead (in seconds of travel) it reads the speed plan.
    pub reaction_time: f64,
    /// Speed error (m/s) that gives full throttle or full brake.
    pub speed_band: f64,
    /// Largest brake command it uses (keeps the rear wheels from locking).
    pub max_brake: f64,
    /// Counter-steer per unit of yaw-rate error (rad of wheel angle per rad/s).
    pub yaw_damping: f64,
}

impl Default for ExpertParams {
    fn default() -> Self {
        ExpertParams {
            lateral_accel: 11.0,
            brake_decel: 9.0,
            max_speed: 85.0,
            min_lookahead: 7.0,
            max_lookahead: 40.0,
            lookahead_time: 0.45,
            reaction_time: 0.35,
            speed_band: 2.5,
            max_brake: 0.85,
            yaw_damping: 0.08,
        }
    }
}

impl ExpertParams {
    /// The same driver at `scale` times the speed: curve speeds (sqrt of the lateral
    /// acceleration) and the top speed scale by `scale`.
    pub fn scaled(self, scale: f64) -> Self {
        ExpertParams { lateral_accel: self.lateral_accel * scale * scale, max_speed: self.max_speed * scale, ..self }
    }
}

/// Most of the car's weight [`load`] counts on in a dip: the plan brakes at up to
/// `1.15 * brake_decel` there (10.35 m/s^2 with the default 9), within what the brakes give
/// at the expert's `max_brake` (about 10.7 m/s^2 before drag).
const MAX_LOAD: f64 = 1.15;

/// The load on the tyres, as a share of the car's weight, at speed `v` (m/s) where the road
/// bends vertically by `vertical` (1/m, negative over a crest): `1 + v^2 vertical / g`, at
/// most [`MAX_LOAD`], and 0 from the speed at which the car leaves the ground over a crest.
fn load(v: f64, vertical: f64) -> f64 {
    (1.0 + v * v * vertical / GRAVITY).clamp(0.0, MAX_LOAD)
}

/// Speed (m/s) from which the car leaves the ground over a crest of vertical curvature
/// `vertical` (1/m, negative); infinite elsewhere.
fn takeoff_speed(vertical: f64) -> f64 {
    if vertical < 0.0 { (GRAVITY / -vertical).sqrt() } else { f64::INFINITY }
}

/// Where a car that leaves the ground at station `k`, at speed `v` (m/s) along a road of slope
/// `slope`, comes down again: the first station whose road the ballistic path reaches (drag
/// neglected; at most 200 m on).
fn landing(st: &[CenterPose], k: usize, slope: f64, v: f64, ds: f64) -> usize {
    let n = st.len();
    let steps = ((200.0 / ds).ceil() as usize).min(n - 1);
    (1..=steps)
        .find(|&j| {
            let x = j as f64 * ds;
            st[k].z + slope * x - GRAVITY * x * x / (2.0 * v * v) <= st[(k + j) % n].z
        })
        .map_or((k + steps) % n, |j| (k + j) % n)
}

/// The expert's speed plan for one track.
#[derive(Clone, Debug)]
pub struct ExpertPlan {
    pub params: ExpertParams,
    /// Allowed speed at each station (m/s).
    allowed: Vec<f64>,
    ds: f64,
}

impl ExpertPlan {
    pub fn new(track: &Track, params: ExpertParams) -> Self {
        let st = track.stations();
        let n = st.len();
        let ds = track.station_spacing();
        // The road's vertical curvature (1/m, negative over a crest), over +-3 stations so that
        // the kinks between TORCS's elevation steps read as the bend the car's wheels follow.
        let z = |i: usize| st[i % n].z;
        let w = 3;
        let vertical: Vec<f64> =
            (0..n).map(|i| (z(i + w) - 2.0 * z(i) + z(i + n - w)) / (w as f64 * ds).powi(2)).collect();
        let slope: Vec<f64> = (0..n).map(|i| (z(i + 1) - z(i + n - 1)) / (2.0 * ds)).collect();
        // Curve speed at each station: use the tightest curvature within +-3 m so that a
        // short tight step is not missed between stations.
        let curve: Vec<f64> = (0..n)
            .map(|i| {
                let k = (0..7).map(|j| st[(i + n + j - 3) % n].curvature.abs()).fold(0.0, f64::max);
                if k > 1e-9 { (params.lateral_accel / k).sqrt().min(params.max_speed) } else { params.max_speed }
            })
            .collect();
        let mut allowed = curve;
        // Backward passes around the ring: v_i = min(curve_i, sqrt(v_{i+1}^2 + 2 a ds)), the
        // deceleration `a` = `brake_decel` times the load on the tyres at that speed: more in a
        // dip, less over a crest, none where the car flies off it (it cannot brake in the air,
        // so it brakes before the crest instead of arriving too fast at the curve after it).
        for _ in 0..2 {
            for k in (0..n).rev() {
                let next = allowed[(k + 1) % n];
                let a = params.brake_decel * load(next, vertical[k]);
                let mut v = allowed[k].min((next * next + 2.0 * a * ds).sqrt());
                // Taking off here, it must come down no faster than the plan allows where it
                // lands (it cannot brake in the air): slow to that, or to the speed from which
                // it stays on the ground; a slower car lands sooner, so check again (a few times).
                let takeoff = takeoff_speed(vertical[k]);
                for _ in 0..8 {
                    let limit = if v > takeoff { allowed[landing(st, k, slope[k], v, ds)] } else { v };
                    if v <= limit {
                        break;
                    }
                    v = limit.max(takeoff);
                }
                allowed[k] = v;
            }
        }
        ExpertPlan { params, allowed, ds }
    }

    /// Allowed speed at distance `s` (m/s).
    pub fn allowed_speed(&self, s: f64) -> f64 {
        let n = self.allowed.len();
        let i = ((s / self.ds).floor() as isize).rem_euclid(n as isize) as usize;
        self.allowed[i].min(self.allowed[(i + 1) % n])
    }

    /// The expert's action (steer, throttle, brake) for a car in state `state` at `loc`.
    pub fn action(&self, track: &Track, car: &CarSpec, loc: &TrackLocation, state: &ChassisState) -> [f32; 3] {
        let p = &self.params;
        let v_local = state.local_velocity();
        let v = (v_local.x as f64).max(0.0);
        let yaw = state.yaw();
        let pos = state.position;

        // Steering: pure pursuit on the centre line.
        let lookahead = (p.min_lookahead + p.lookahead_time * v).clamp(p.min_lookahead, p.max_lookahead);
        let target = track.pose_at(loc.s + lookahead);
        let (dx, dy) = (target.x - pos.x as f64, target.y - pos.y as f64);
        let (c, s) = (yaw.cos(), yaw.sin());
        let (fx, fy) = (c * dx + s * dy, -s * dx + c * dy);
        let dist = (fx * fx + fy * fy).sqrt().max(1.0);
        let bearing = fy.atan2(fx);
        let delta = (2.0 * car.wheelbase * bearing.sin() / dist).atan();
        // Yaw damping: counter-steer when the car rotates faster than the path it steers for.
        let path_yaw_rate = v * 2.0 * bearing.sin() / dist;
        let yaw_rate_error = state.angvel.z as f64 - path_yaw_rate;
        let steer = ((delta - p.yaw_damping * yaw_rate_error) / car.steer_lock).clamp(-1.0, 1.0);

        // Speed: follow the plan, read a reaction time ahead.
        let mut target_v = self.allowed_speed(loc.s + v * p.reaction_time).min(self.allowed_speed(loc.s));
        let heading_error = wrap_angle(loc.heading - yaw).abs();
        let half = track.width() / 2.0;
        if heading_error > 0.35 || loc.lateral.abs() > 0.8 * half {
            target_v = target_v.min(15.0);
        }
        let err = target_v - v;
        let (mut throttle, mut brake) = if err >= 0.0 {
            ((err / p.speed_band).clamp(0.0, 1.0), 0.0)
        } else {
            (0.0, (-err / p.speed_band).clamp(0.0, 1.0))
        };
        // Stability: when the car yaws faster or slower than the path it steers for (a slide
        // or a spin starting), ease off both pedals so the tyres get their grip back.
        let yaw_error = yaw_rate_error.abs();
        let slide = (v_local.y as f64).abs();
        let ease = if yaw_error > 0.12 || slide > 1.5 { (0.12 / yaw_error).min(1.5 / slide.max(1e-6)).clamp(0.25, 1.0) } else { 1.0 };
        throttle *= ease;
        // Braking helps an understeering car (yawing less than the path asks) and hurts an
        // oversteering one.
        let oversteer = yaw_rate_error * (state.angvel.z as f64).signum() > 0.12;
        brake *= p.max_brake * if oversteer { ease } else { 1.0 };
        if v < 1.0 {
            brake = 0.0;
            throttle = throttle.max(0.5);
        }
        [steer as f32, throttle as f32, brake as f32]
    }
}
