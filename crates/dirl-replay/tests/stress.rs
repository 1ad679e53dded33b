#![cfg(not(loom))]
//! Several threads insert while others sample: every sampled row must be exactly a
//! transition that was inserted, with its own obs and next_obs.
mod common;

use common::*;
use dirl_replay::{Lane, ObsDtype, ReplayRing};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

fn stress(capacity: usize, writers: u64, samplers: u64, n: usize, steps: u64, flen: usize) {
    let ring = Arc::new(ReplayRing::new(capacity, &[flen], ObsDtype::U8, 3, 42).unwrap());
    let done = Arc::new(AtomicBool::new(false));
    let ws: Vec<_> = (0..writers)
        .map(|w| {
            let ring = ring.clone();
            std::thread::spawn(move || {
                let mut lane = Lane::new();
                for t in 0..steps {
                    insert_step(&ring, &mut lane, w, n, t, flen);
                }
            })
        })
        .collect();
    let ss: Vec<_> = (0..samplers)
        .map(|s| {
            let (ring, done) = (ring.clone(), done.clone());
            std::thread::spawn(move || {
                let mut out = Out::new(32, flen);
                let mut rows = 0u64;
                let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(s);
                while !done.load(Ordering::Relaxed) {
                    if ring.is_empty() {
                        std::thread::yield_now();
                        continue;
                    }
                    match ring.sample_with(&mut rng, &mut out.view()) {
                        Ok(()) => {
                            for r in 0..32 {
                                out.check_row(r, flen);
                            }
                            rows += 32;
                        }
                        // Both transient while several writers lap a tiny ring: `len()` can
                        // read 0 right after `is_empty()` was false (found by Miri; see
                        // ReplayError::Empty).
                        Err(dirl_replay::ReplayError::Starved(_) | dirl_replay::ReplayError::Empty) => {}
                        Err(e) => panic!("{e}"),
                    }
                }
                rows
            })
        })
        .collect();
    for w in ws {
        w.join().unwrap();
    }
    done.store(true, Ordering::Relaxed);
    let rows: u64 = ss.into_iter().map(|s| s.join().unwrap()).sum();
    assert!(rows > 0);
    assert!(ring.len() <= capacity);
    // Quiescent: everything is sampleable and right.
    let mut out = Out::new(1000, flen);
    ring.sample_into(&mut out.view()).unwrap();
    for r in 0..1000 {
        out.check_row(r, flen);
    }
}

#[test]
fn two_writers_two_samplers_small_ring() {
    // A tiny ring: writers lap the samplers all the time.
    stress(37, 2, 2, 3, 20_000, 203);
}

#[test]
fn three_writers_one_sampler_medium_ring() {
    stress(1021, 3, 1, 8, 5_000, 64);
}

#[test]
fn large_frames_two_writers_one_sampler() {
    // Frames of 16 KiB: the samplers' batches of 32 (1 MiB) take the parallel gather path.
    stress(300, 2, 1, 4, 150, 16 * 1024);
}
