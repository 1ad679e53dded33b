//! The car drives like a TORCS road car, the expert laps every track, and batches are
//! deterministic whatever the thread count.

mod common;

use std::sync::Arc;

use dirl_sim::env::{Env, EnvConfig};
use dirl_sim::sensors::SENSOR_COUNT;
use dirl_sim::track::{Track, BUILTIN_TRACKS};
use dirl_sim::vec_env::{StepOutputs, VecEnv};

/// A 4 km straight closed by two wide half circles.
fn long_oval() -> Track {
    let xml = r#"<?xml version="1.0"?>
<params name="oval"><section name="Header"><attstr name="name" val="long oval"/></section>
<section name="Main Track"><attnum name="width" unit="m" val="15"/>
<section name="Track Segments">
<section name="a"><attstr name="type" val="str"/><attnum name="lg" unit="m" val="4000"/></section>
<section name="b"><attstr name="type" val="lft"/><attnum name="radius" unit="m" val="400"/><attnum name="arc" unit="deg" val="180"/></section>
<section name="c"><attstr name="type" val="str"/><attnum name="lg" unit="m" val="4000"/></section>
<section name="d"><attstr name="type" val="lft"/><attnum name="radius" unit="m" val="400"/><attnum name="arc" unit="deg" val="180"/></section>
</section></section></params>"#;
    Track::from_xml(xml, "long-oval.xml").unwrap()
}

fn env_on(track: Track) -> Env {
    let mut cfg = EnvConfig::new(track);
    cfg.max_steps = 1_000_000;
    Env::new(Arc::new(cfg), 7)
}

/// A car on dirl-speedway, with `configure` applied to the default configuration.
fn speedway_env(seed: u64, configure: impl FnOnce(&mut EnvConfig)) -> Env {
    let mut cfg = EnvConfig::new(Track::load("dirl-speedway").unwrap());
    configure(&mut cfg);
    Env::new(Arc::new(cfg), seed)
}

/// Steering that keeps the car on the axis of a straight.
fn hold_axis(env: &Env) -> f32 {
    let s = env.sensors();
    (2.0 * s.angle - 0.3 * s.track_pos).clamp(-1.0, 1.0) as f32
}

#[test]
fn top_speed_on_a_long_straight_is_above_200_kmh() {
    let mut env = env_on(long_oval());
    let mut top = 0.0f64;
    while env.sensors().dist_from_start < 3900.0 {
        let o = env.step([hold_axis(&env), 1.0, 0.0]);
        assert!(!o.terminated, "left the road at {} m", env.sensors().dist_from_start);
        top = top.max(env.sensors().speed_x);
    }
    eprintln!("top speed on a 4 km straight: {top:.1} km/h");
    assert!(top >= 200.0, "top speed {top:.1} km/h");
    assert!(top < 330.0, "top speed {top:.1} km/h is not a road car's");
}

#[test]
fn brakes_from_200_kmh_to_standstill_in_100_to_150_m() {
    let mut env = env_on(long_oval());
    env.place(100.0, 0.0, 0.0, 200.0 / 3.6);
    // Let the suspension settle for a few steps at speed before braking.
    for _ in 0..10 {
        env.step([hold_axis(&env), 0.6, 0.0]);
    }
    let v0 = env.sensors().speed_x;
    let s0 = env.sensors().dist_raced;
    while env.sensors().speed_x > 0.5 {
        let o = env.step([hold_axis(&env), 0.0, 1.0]);
        assert!(!o.terminated);
    }
    let d = env.sensors().dist_raced - s0;
    // Scale to exactly 200 km/h (distance goes with the square of the speed).
    let d200 = d * (200.0 / v0).powi(2);
    eprintln!("braking from {v0:.1} km/h: {d:.1} m (scaled to 200 km/h: {d200:.1} m)");
    assert!((100.0..=150.0).contains(&d200), "braking distance from 200 km/h: {d200:.1} m (from {v0:.1} km/h: {d:.1} m)");
}

/// Drives a lap with the expert's steering at a held speed; returns whether it completed.
fn lap_at_constant_speed(track: Track, kmh: f64) -> Result<(), String> {
    let mut env = env_on(track);
    let len = env.config().track.length();
    for _ in 0..200_000 {
        let a = env.expert_action();
        let v = env.sensors().speed_x;
        let throttle = ((kmh - v) / 5.0).clamp(0.0, 1.0) as f32;
        let brake = ((v - kmh) / 5.0).clamp(0.0, 1.0) as f32;
        let o = env.step([a[0], throttle, brake]);
        if o.terminated {
            return Err(format!("ended at {:.0} m: {:?}", env.info().dist_raced, env.info()));
        }
        if env.info().dist_raced > len {
            return Ok(());
        }
    }
    Err("no lap in 200,000 steps".into())
}

#[test]
fn at_50_kmh_it_takes_every_curve_of_g_track_1() {
    let Some(path) = common::shared_track("g-track-1") else { return };
    lap_at_constant_speed(Track::load_file(&path).unwrap(), 50.0).unwrap();
}

#[test]
fn much_too_fast_into_a_tight_curve_it_slides_wide() {
    // dirl-technical's hairpin: a left curve of radius 25 m. Enter it at 150 km/h, steering as
    // the expert would but without braking: the car must leave the road on the outside (right).
    let track = Track::load("dirl-technical").unwrap();
    let hairpin = track.geometry.segments.iter().find(|s| s.name == "hairpin").unwrap().clone();
    let mut env = env_on(track);
    env.place(hairpin.s0 - 5.0, 0.0, 0.0, 150.0 / 3.6);
    let mut last = 0.0;
    for _ in 0..500 {
        let a = env.expert_action();
        let o = env.step([a[0], 0.3, 0.0]);
        last = env.sensors().track_pos;
        if o.terminated {
            break;
        }
    }
    assert!(env.info().off_track || env.info().crashed, "it held a 25 m curve at 150 km/h");
    assert!(last < -0.9, "it left on the inside (trackPos {last:.2}); a car past its grip slides wide");
}

#[test]
fn the_expert_laps_every_builtin_and_shared_track() {
    let mut tracks: Vec<Track> = BUILTIN_TRACKS.iter().map(|n| Track::load(n).unwrap()).collect();
    for &(name, _, _) in common::SHARED_TRACKS {
        if let Some(p) = common::shared_track(name) {
            tracks.push(Track::load_file(&p).unwrap());
        }
    }
    for track in tracks {
        let name = track.name.clone();
        let mut env = env_on(track);
        let mut steps = 0u32;
        while env.info().lap < 1 {
            let o = env.step(env.expert_action());
            steps += 1;
            assert!(!o.terminated, "{name}: the expert's episode ended: {:?}", env.info());
            assert!(steps < 20_000, "{name}: no lap in 400 s");
        }
        let avg = env.info().dist_raced / (steps as f64 * 0.02) * 3.6;
        eprintln!("{name}: lap {:.2} s, average {avg:.1} km/h", env.info().lap_time);
        if name == "CG Speedway number 1" {
            assert!(avg >= 100.0, "{name}: average {avg:.1} km/h");
        }
    }
}

fn run_batch(threads: usize, steps: usize) -> Vec<f32> {
    let mut cfg = EnvConfig::new(Track::load("dirl-technical").unwrap());
    cfg.start = dirl_sim::env::StartMode::Random;
    cfg.perturb = 0.5;
    cfg.max_steps = 300;
    let n = 16;
    let mut v = VecEnv::new(cfg, n, 1234, Some(threads)).unwrap();
    let mut sensors = vec![0.0; n * SENSOR_COUNT];
    let mut rewards = vec![0.0; n];
    let (mut term, mut trunc) = (vec![false; n], vec![false; n]);
    let mut infos = vec![Default::default(); n];
    let mut all = Vec::new();
    let mut actions = vec![0.0f32; 3 * n];
    for step in 0..steps {
        v.expert_actions(&mut actions);
        // Make the batch drive differently per car and per step, with resets.
        for (i, a) in actions.chunks_mut(3).enumerate() {
            a[0] += 0.3 * (((step * 7 + i * 13) % 17) as f32 / 17.0 - 0.5);
        }
        v.step(
            &actions,
            StepOutputs { sensors: &mut sensors, rewards: &mut rewards, terminated: &mut term, truncated: &mut trunc, infos: &mut infos },
        )
        .unwrap();
        all.extend_from_slice(&sensors);
        all.extend_from_slice(&rewards);
    }
    all
}

#[test]
fn same_seed_same_sensors_with_1_and_2_threads() {
    let a = run_batch(1, 1000);
    let b = run_batch(2, 1000);
    assert_eq!(a.len(), b.len());
    let first_diff = a.iter().zip(&b).position(|(x, y)| x.to_bits() != y.to_bits());
    assert!(first_diff.is_none(), "differ at value {first_diff:?}");
    // And the run is not trivially constant.
    assert!(a.iter().any(|x| *x != a[0]));
}

#[test]
fn a_car_that_stands_still_for_two_seconds_has_failed() {
    let env_with = |stall_time: f64| speedway_env(3, |cfg| cfg.stall_time = stall_time);
    let mut env = env_with(2.0);
    for step in 1..=100 {
        let o = env.step([0.0, 0.0, 1.0]);
        if step < 100 {
            assert!(!o.terminated && !env.info().stalled, "ended at step {step}: {:?}", env.info());
        } else {
            assert!(o.terminated && env.info().stalled, "still running after 2 s: {:?}", env.info());
            // The penalty, plus the car's last creep as it settles on its springs.
            assert!((o.reward - env.config().reward_params.fail_penalty).abs() < 0.01, "reward {}", o.reward);
        }
    }
    // Off: standing still goes on for ever.
    let mut env = env_with(0.0);
    for _ in 0..500 {
        assert!(!env.step([0.0, 0.0, 1.0]).terminated);
    }
    // Driving away from the line at full throttle is never a stall, and slowing down is not
    // one until the car has been slow for the whole window.
    let mut env = env_with(2.0);
    for _ in 0..300 {
        assert!(!env.step([hold_axis(&env), 1.0, 0.0]).terminated, "{:?}", env.info());
    }
    let mut slow = 0;
    loop {
        let o = env.step([hold_axis(&env), 0.0, 1.0]);
        slow = if env.sensors().speed_x < 5.0 { slow + 1 } else { 0 };
        if o.terminated {
            assert!(env.info().stalled && slow == 100, "{:?} after {slow} slow steps", env.info());
            break;
        }
    }
}

#[test]
fn an_action_repeated_k_times_is_k_control_steps_with_the_rewards_summed() {
    let env_with = |repeat: u32| speedway_env(5, |cfg| cfg.action_repeat = repeat);
    let (mut single, mut repeated) = (env_with(1), env_with(4));
    for step in 0..50 {
        let action = [0.3 * ((step % 7) as f32 / 7.0 - 0.5), 0.8, 0.0];
        let mut sum = 0.0;
        for _ in 0..4 {
            sum += single.step(action).reward;
        }
        let o = repeated.step(action);
        assert!(!o.terminated && !o.truncated);
        assert_eq!(o.reward.to_bits(), sum.to_bits(), "step {step}: {} against {sum}", o.reward);
        assert_eq!(repeated.sensors(), single.sensors(), "step {step}");
        assert_eq!(repeated.info().steps, single.info().steps);
    }
    assert_eq!(repeated.info().steps, 200);
    // An episode that ends inside a repeat ends there: a stall after exactly 2 s = 100 control
    // steps, i.e. during the 25th action of 4 steps, and the reward is counted to that step only.
    let mut env = env_with(4);
    let mut last = Default::default();
    for _ in 0..25 {
        last = env.step([0.0, 0.0, 1.0]);
    }
    assert!(last.terminated && env.info().stalled && env.info().steps == 100, "{last:?} {:?}", env.info());
    // Truncation too: max_steps 10 with a repeat of 4 ends on the third action, after 10 steps.
    let mut env = speedway_env(5, |cfg| {
        cfg.action_repeat = 4;
        cfg.max_steps = 10;
    });
    assert!(!env.step([0.0, 1.0, 0.0]).truncated && !env.step([0.0, 1.0, 0.0]).truncated);
    assert!(env.step([0.0, 1.0, 0.0]).truncated && env.info().steps == 10);
}

#[test]
fn action_repeat_is_validated() {
    let mut cfg = EnvConfig::new(Track::load("dirl-speedway").unwrap());
    cfg.action_repeat = 0;
    assert!(VecEnv::new(cfg.clone(), 1, 0, Some(1)).is_err());
    cfg.action_repeat = 101;
    assert!(VecEnv::new(cfg, 1, 0, Some(1)).is_err());
}
