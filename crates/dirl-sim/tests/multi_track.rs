//! Batches whose cars drive different tracks: each car is the car it would be in a batch of
//! its own track, results do not depend on the thread count, and cars move between tracks.

use dirl_sim::env::{EnvConfig, EnvInfo, StartMode};
use dirl_sim::sensors::SENSOR_COUNT;
use dirl_sim::track::{Track, BUILTIN_TRACKS};
use dirl_sim::vec_env::{round_robin, StepOutputs, VecEnv};

fn config(name: &str) -> EnvConfig {
    let mut cfg = EnvConfig::new(Track::load(name).unwrap());
    cfg.start = StartMode::Random;
    cfg.perturb = 0.5;
    cfg.max_steps = 150;
    cfg
}

/// Buffers for one step of `n` cars.
struct Out {
    sensors: Vec<f32>,
    rewards: Vec<f32>,
    term: Vec<bool>,
    trunc: Vec<bool>,
    infos: Vec<EnvInfo>,
}

impl Out {
    fn new(n: usize) -> Self {
        Out { sensors: vec![0.0; n * SENSOR_COUNT], rewards: vec![0.0; n], term: vec![false; n], trunc: vec![false; n], infos: vec![EnvInfo::default(); n] }
    }
    fn views(&mut self) -> StepOutputs<'_> {
        StepOutputs { sensors: &mut self.sensors, rewards: &mut self.rewards, terminated: &mut self.term, truncated: &mut self.trunc, infos: &mut self.infos }
    }
}

/// `steps` steps of expert driving with per-car, per-step steering offsets (so that some cars
/// leave the road and reset): each car's sensors and reward at every step, car by car.
fn drive(v: &mut VecEnv, steps: usize) -> Vec<Vec<f32>> {
    let n = v.num_envs();
    let mut out = Out::new(n);
    let mut actions = vec![0.0f32; 3 * n];
    let mut per_car = vec![Vec::new(); n];
    for step in 0..steps {
        v.expert_actions(&mut actions);
        for (i, a) in actions.chunks_mut(3).enumerate() {
            a[0] += 0.4 * (((step * 7 + i * 13) % 17) as f32 / 17.0 - 0.5);
        }
        v.step(&actions, out.views()).unwrap();
        for (i, car) in per_car.iter_mut().enumerate() {
            car.extend_from_slice(&out.sensors[i * SENSOR_COUNT..(i + 1) * SENSOR_COUNT]);
            car.push(out.rewards[i]);
        }
    }
    per_car
}

fn mixed(n: usize, threads: usize) -> VecEnv {
    let configs = BUILTIN_TRACKS.iter().map(|t| config(t)).collect::<Vec<_>>();
    VecEnv::with_tracks(configs, round_robin(n, BUILTIN_TRACKS.len()), 99, Some(threads)).unwrap()
}

#[test]
fn mixed_tracks_are_deterministic_whatever_the_thread_count() {
    let a = drive(&mut mixed(12, 1), 400);
    let b = drive(&mut mixed(12, 2), 400);
    assert_eq!(a, b);
}

#[test]
fn each_car_drives_as_in_a_batch_of_its_own_track() {
    let n = 9;
    let multi = drive(&mut mixed(n, 2), 300);
    for (k, name) in BUILTIN_TRACKS.iter().enumerate() {
        let single = drive(&mut VecEnv::new(config(name), n, 99, Some(2)).unwrap(), 300);
        for i in (k..n).step_by(BUILTIN_TRACKS.len()) {
            assert_eq!(multi[i], single[i], "car {i} on {name}");
        }
    }
    // and the tracks do differ: car 0 and car 1 see different roads
    assert_ne!(multi[0], multi[1]);
}

#[test]
fn reset_on_moves_cars_to_other_tracks() {
    let n = 6;
    let mut v = mixed(n, 2);
    assert_eq!(v.track_of(), &[0, 1, 2, 0, 1, 2]);
    let mut out = Out::new(n);
    let moved = [2, 2, 2, 1, 0, 1];
    v.reset_on(Some(5), &moved, out.views()).unwrap();
    assert_eq!(v.track_of(), &moved);
    for (i, env) in v.envs().iter().enumerate() {
        assert_eq!(env.config().track.name, v.configs()[moved[i]].track.name, "car {i}");
    }
    // Each moved car is now the car it would be on that track from the start.
    let after = drive(&mut v, 200);
    let mut fresh = VecEnv::with_tracks(BUILTIN_TRACKS.iter().map(|t| config(t)).collect(), moved.to_vec(), 5, Some(1)).unwrap();
    let mut o = Out::new(n);
    fresh.reset(Some(5), o.views());
    assert_eq!(after, drive(&mut fresh, 200));

    v.set_track(0, 1).unwrap();
    assert_eq!(v.track_of()[0], 1);
    assert_eq!(v.envs()[0].config().track.name, v.configs()[1].track.name);
}

#[test]
fn bad_track_assignments_are_errors() {
    let configs = || vec![config("dirl-speedway"), config("dirl-spirals")];
    let err = |r: dirl_sim::error::Result<VecEnv>| r.err().map(|e| e.to_string()).unwrap_or_default();
    assert!(err(VecEnv::with_tracks(configs(), vec![0, 2], 0, Some(1))).contains("assigned track 2"));
    assert!(err(VecEnv::with_tracks(vec![], vec![0], 0, Some(1))).contains("at least one track"));
    assert!(err(VecEnv::with_tracks(configs(), vec![], 0, Some(1))).contains("num_envs"));
    let mut v = VecEnv::with_tracks(configs(), vec![0, 1], 0, Some(1)).unwrap();
    let mut out = Out::new(2);
    assert!(v.reset_on(None, &[0], out.views()).unwrap_err().to_string().contains("track_of must hold 2"));
    assert!(v.reset_on(None, &[0, 5], out.views()).unwrap_err().to_string().contains("assigned track 5"));
    assert!(v.set_track(2, 0).unwrap_err().to_string().contains("car 2"));
    assert!(v.set_track(0, 2).unwrap_err().to_string().contains("track 2"));
}
