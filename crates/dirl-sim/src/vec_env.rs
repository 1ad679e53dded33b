//! A batch of independent cars stepped together, in parallel on a rayon pool.
//!
//! Auto-reset follows gymnasium's NEXT_STEP mode: the step on which a car's episode ends
//! returns its final observation with `terminated` or `truncated` set; the next call to
//! [`VecEnv::step`] resets that car (its action is ignored) and returns the first
//! observation of the new episode with reward 0 and both flags false.
//!
//! Cars may drive different tracks in one batch ([`VecEnv::with_tracks`]): each car has the
//! configuration of its track, a multi-track batch is stepped exactly as a single-track one,
//! and [`VecEnv::set_track`] moves a car to another track of the batch (for curricula).
//!
//! Determinism: each car owns its world and its random generator (seeded from the batch seed
//! and its index), and writes only its own rows of the outputs, so results do not depend on
//! the number of threads or on how rayon splits the work.

use std::sync::Arc;

use rayon::prelude::*;

use crate::env::{Env, EnvConfig, EnvInfo, StepOutcome};
use crate::error::{Result, SimError};
use crate::sensors::SENSOR_COUNT;

/// Most cars one batch may have.
pub const MAX_ENVS: usize = 65_536;

/// The seed of car `index` of a batch seeded with `seed` (SplitMix64 of both).
pub fn env_seed(seed: u64, index: usize) -> u64 {
    let mut z = seed ^ (index as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(0xD1B5_4A32_D192_ED03);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn check_num_envs(num_envs: usize) -> Result<()> {
    if num_envs == 0 || num_envs > MAX_ENVS {
        return Err(SimError::invalid(format!("num_envs must be in 1..={MAX_ENVS}, got {num_envs}")));
    }
    Ok(())
}

/// Every car's track index must name one of the batch's `num_tracks` tracks.
fn check_assignment(track_of: &[usize], num_tracks: usize) -> Result<()> {
    match track_of.iter().enumerate().find(|(_, k)| **k >= num_tracks) {
        Some((car, &k)) => Err(SimError::invalid(format!("car {car} is assigned track {k}, but the batch has {num_tracks} tracks"))),
        None => Ok(()),
    }
}

/// The round-robin assignment of `num_envs` cars to `num_tracks` tracks: car i drives track
/// `i % num_tracks`.
pub fn round_robin(num_envs: usize, num_tracks: usize) -> Vec<usize> {
    (0..num_envs).map(|i| i % num_tracks.max(1)).collect()
}

/// Per-car outputs of a step, one row per car. The binding crate points these at the numpy
/// arrays it returns.
pub struct StepOutputs<'a> {
    pub sensors: &'a mut [f32],
    pub rewards: &'a mut [f32],
    pub terminated: &'a mut [bool],
    pub truncated: &'a mut [bool],
    pub infos: &'a mut [EnvInfo],
}

pub struct VecEnv {
    envs: Vec<Env>,
    /// One configuration per track of the batch; car i drives `configs[track_of[i]]`.
    configs: Vec<Arc<EnvConfig>>,
    track_of: Vec<usize>,
    /// Cars whose episode ended on the last step, to be reset on the next.
    pending_reset: Vec<bool>,
    pool: rayon::ThreadPool,
    seed: u64,
}

impl VecEnv {
    /// `num_envs` cars on the track of `cfg`. `threads`: worker threads (None: one per core).
    pub fn new(cfg: EnvConfig, num_envs: usize, seed: u64, threads: Option<usize>) -> Result<Self> {
        check_num_envs(num_envs)?;
        Self::with_tracks(vec![cfg], vec![0; num_envs], seed, threads)
    }

    /// Cars on several tracks in one batch: `configs` holds one configuration per track, and
    /// car i drives `configs[track_of[i]]` (see [`round_robin`] for the usual assignment).
    pub fn with_tracks(configs: Vec<EnvConfig>, track_of: Vec<usize>, seed: u64, threads: Option<usize>) -> Result<Self> {
        if configs.is_empty() {
            return Err(SimError::invalid("a batch needs at least one track"));
        }
        for cfg in &configs {
            cfg.validate()?;
        }
        let num_envs = track_of.len();
        check_num_envs(num_envs)?;
        check_assignment(&track_of, configs.len())?;
        let threads = threads.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1));
        if threads == 0 || threads > 1024 {
            return Err(SimError::invalid(format!("threads must be in 1..=1024, got {threads}")));
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("dirl-env-{i}"))
            .build()
            .map_err(|e| SimError::invalid(format!("cannot start {threads} threads: {e}")))?;
        let configs: Vec<Arc<EnvConfig>> = configs.into_iter().map(Arc::new).collect();
        let envs = pool.install(|| {
            track_of.par_iter().enumerate().map(|(i, &k)| Env::new(configs[k].clone(), env_seed(seed, i))).collect()
        });
        Ok(VecEnv { envs, configs, track_of, pending_reset: vec![false; num_envs], pool, seed })
    }

    pub fn num_envs(&self) -> usize {
        self.envs.len()
    }

    /// The configuration of the batch's first track (the only one of a single-track batch).
    pub fn config(&self) -> &Arc<EnvConfig> {
        &self.configs[0]
    }

    /// One configuration per track of the batch.
    pub fn configs(&self) -> &[Arc<EnvConfig>] {
        &self.configs
    }

    /// The track index of each car (into [`VecEnv::configs`]).
    pub fn track_of(&self) -> &[usize] {
        &self.track_of
    }

    /// Moves car `index` to track `track` of the batch and starts a new episode there (its
    /// pending auto-reset, if any, is consumed by this).
    pub fn set_track(&mut self, index: usize, track: usize) -> Result<()> {
        if index >= self.envs.len() {
            return Err(SimError::invalid(format!("car {index} does not exist: the batch has {} cars", self.envs.len())));
        }
        if track >= self.configs.len() {
            return Err(SimError::invalid(format!("track {track} does not exist: the batch has {} tracks", self.configs.len())));
        }
        self.track_of[index] = track;
        self.pending_reset[index] = false;
        self.envs[index].set_config(self.configs[track].clone(), None);
        Ok(())
    }

    fn check_track_of(&self, track_of: &[usize]) -> Result<()> {
        if track_of.len() != self.envs.len() {
            return Err(SimError::invalid(format!("track_of must hold {} track indices, got {}", self.envs.len(), track_of.len())));
        }
        check_assignment(track_of, self.configs.len())
    }

    pub fn envs(&self) -> &[Env] {
        &self.envs
    }

    /// Mutable access to one car (to place it in a chosen state, for tests and tools).
    pub fn env_mut(&mut self, index: usize) -> &mut Env {
        self.pending_reset[index] = false;
        &mut self.envs[index]
    }

    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// [`VecEnv::reset`], with every car first moved to the track `track_of[i]` (for curricula).
    pub fn reset_on(&mut self, seed: Option<u64>, track_of: &[usize], out: StepOutputs<'_>) -> Result<()> {
        self.check_track_of(track_of)?;
        self.track_of.copy_from_slice(track_of);
        self.reset(seed, out);
        Ok(())
    }

    /// Resets every car (on its track of [`VecEnv::track_of`]); with `seed`, re-seeds the
    /// batch (car i gets `env_seed(seed, i)`).
    pub fn reset(&mut self, seed: Option<u64>, out: StepOutputs<'_>) {
        if let Some(s) = seed {
            self.seed = s;
        }
        let base = seed;
        self.pending_reset.iter_mut().for_each(|p| *p = false);
        let StepOutputs { sensors, rewards, terminated, truncated, infos } = out;
        let (configs, track_of) = (&self.configs, &self.track_of);
        self.pool.install(|| {
            self.envs
                .par_iter_mut()
                .zip(sensors.par_chunks_mut(SENSOR_COUNT))
                .zip(infos.par_iter_mut())
                .enumerate()
                .for_each(|(i, ((env, sens), info))| {
                    let seed = base.map(|s| env_seed(s, i));
                    let cfg = &configs[track_of[i]];
                    if Arc::ptr_eq(env.config(), cfg) {
                        env.reset(seed);
                    } else {
                        env.set_config(cfg.clone(), seed);
                    }
                    env.sensors().write(sens);
                    *info = *env.info();
                });
        });
        rewards.iter_mut().for_each(|r| *r = 0.0);
        terminated.iter_mut().for_each(|t| *t = false);
        truncated.iter_mut().for_each(|t| *t = false);
    }

    /// Checks a batch of actions: `num_envs * 3` finite numbers.
    pub fn check_actions(&self, actions: &[f32]) -> Result<()> {
        let n = self.envs.len();
        if actions.len() != 3 * n {
            return Err(SimError::invalid(format!(
                "actions must hold {n} x 3 values (steer, throttle, brake), got {}",
                actions.len()
            )));
        }
        if let Some(i) = actions.iter().position(|a| !a.is_finite()) {
            return Err(SimError::invalid(format!(
                "action of env {} ({}) is not finite: {}",
                i / 3,
                ["steer", "throttle", "brake"][i % 3],
                actions[i]
            )));
        }
        Ok(())
    }

    /// Steps every car with its row of `actions` (steer, throttle, brake).
    pub fn step(&mut self, actions: &[f32], out: StepOutputs<'_>) -> Result<()> {
        self.step_with_gears(actions, None, out)
    }

    /// [`VecEnv::step`] with each car's gear chosen by its driver (-1..=6; `None`: automatic).
    pub fn step_with_gears(&mut self, actions: &[f32], gears: Option<&[i32]>, out: StepOutputs<'_>) -> Result<()> {
        self.check_actions(actions)?;
        if let Some(g) = gears {
            if g.len() != self.envs.len() {
                return Err(SimError::invalid(format!("gears must hold {} values, got {}", self.envs.len(), g.len())));
            }
            if let Some(bad) = g.iter().find(|&&x| !(-1..=6).contains(&x)) {
                return Err(SimError::invalid(format!("gear must be in -1..=6, got {bad}")));
            }
        }
        let StepOutputs { sensors, rewards, terminated, truncated, infos } = out;
        let pending = &mut self.pending_reset;
        self.pool.install(|| {
            self.envs
                .par_iter_mut()
                .zip(pending.par_iter_mut())
                .zip(actions.par_chunks(3))
                .zip(sensors.par_chunks_mut(SENSOR_COUNT))
                .zip(rewards.par_iter_mut())
                .zip(terminated.par_iter_mut())
                .zip(truncated.par_iter_mut())
                .zip(infos.par_iter_mut())
                .enumerate()
                .for_each(|(i, (((((((env, pending), a), sens), r), term), trunc), info))| {
                    let outcome = if *pending {
                        env.reset(None);
                        *pending = false;
                        StepOutcome::default()
                    } else {
                        let o = env.step_with_gear([a[0], a[1], a[2]], gears.map(|g| g[i]));
                        *pending = o.terminated || o.truncated;
                        o
                    };
                    env.sensors().write(sens);
                    *r = outcome.reward as f32;
                    *term = outcome.terminated;
                    *trunc = outcome.truncated;
                    *info = *env.info();
                });
        });
        Ok(())
    }

    /// The expert's action for every car's current state, as rows of (steer, throttle, brake).
    pub fn expert_actions(&self, out: &mut [f32]) {
        self.pool.install(|| {
            self.envs.par_iter().zip(out.par_chunks_mut(3)).for_each(|(env, o)| o.copy_from_slice(&env.expert_action()));
        });
    }
}
