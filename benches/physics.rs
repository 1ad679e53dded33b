//! Env steps per second (physics + sensors + reward, no rendering) for batches of 1, 16 and
//! 256 cars on the default track, the expert driving (its actions computed outside the timed
//! region). Run: `cargo bench --bench physics`.

use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use dirl_sim::env::{EnvConfig, StartMode};
use dirl_sim::sensors::SENSOR_COUNT;
use dirl_sim::track::{Track, DEFAULT_TRACK};
use dirl_sim::vec_env::{StepOutputs, VecEnv};

fn bench_steps(c: &mut Criterion) {
    let track = Track::load(DEFAULT_TRACK).unwrap();
    let mut group = c.benchmark_group("vec_env_step");
    group.sample_size(20).measurement_time(Duration::from_secs(6));
    for &n in &[1usize, 16, 256] {
        let mut cfg = EnvConfig::new(track.clone());
        cfg.start = StartMode::Random;
        let mut env = VecEnv::new(cfg, n, 0, None).unwrap();
        let mut actions = vec![0.0f32; 3 * n];
        let mut sensors = vec![0.0; n * SENSOR_COUNT];
        let mut rewards = vec![0.0; n];
        let (mut term, mut trunc) = (vec![false; n], vec![false; n]);
        let mut infos = vec![Default::default(); n];
        group.throughput(Throughput::Elements(n as u64));
        group.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter_custom(|iters| {
                let mut timed = Duration::ZERO;
                for _ in 0..iters {
                    env.expert_actions(&mut actions);
                    let t0 = Instant::now();
                    env.step(
                        &actions,
                        StepOutputs { sensors: &mut sensors, rewards: &mut rewards, terminated: &mut term, truncated: &mut trunc, infos: &mut infos },
                    )
                    .unwrap();
                    timed += t0.elapsed();
                }
                timed
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_steps);
criterion_main!(benches);
