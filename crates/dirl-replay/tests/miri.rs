#![cfg(not(loom))]
//! Small versions of the ring's tests, sized for Miri (`scripts/test-miri.sh`, which runs
//! `cargo +nightly miri test -p dirl-replay --test miri`): every path of the insert/sample
//! code once (partial last words, aligned and unaligned output buffers, u8 and f32 frames,
//! wrap-around, the two-thread gather, save/load), and real threads inserting while another
//! samples, so that Miri's data-race and undefined-behaviour checks see the protocol run.
//! They run (fast) in the normal test suite too.
mod common;

use common::*;
use dirl_replay::{Batch, Lane, ObsDtype, ReplayRing, SampleOut};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

#[test]
fn insert_sample_and_wrap_around_with_partial_words() {
    // 13-byte frames: one whole word and a partial one; capacity 11 wraps after a few steps.
    let flen = 13;
    let ring = ReplayRing::new(11, &[flen], ObsDtype::U8, 3, 1).unwrap();
    let mut lane = Lane::new();
    for t in 0..8 {
        insert_step(&ring, &mut lane, 0, 2, t, flen);
        sample_check(&ring, 4, flen);
    }
    assert!(ring.len() <= 11);
}

#[test]
fn unaligned_output_buffers_take_the_bytewise_path() {
    let flen = 24;
    let ring = ReplayRing::new(16, &[flen], ObsDtype::U8, 3, 2).unwrap();
    let mut lane = Lane::new();
    for t in 0..3 {
        insert_step(&ring, &mut lane, 0, 2, t, flen);
    }
    let b = 3;
    // One byte into a u64-aligned buffer: the obs output is not 8-byte aligned.
    let mut raw = vec![0u64; (b * flen).div_ceil(8) + 1];
    let bytes: &mut [u8] = dirl_replay::bytemuck::cast_slice_mut(&mut raw);
    let obs = &mut bytes[1..1 + b * flen];
    let mut out = Out::new(b, flen);
    ring.sample_into(&mut SampleOut {
        obs,
        actions: &mut out.act,
        rewards: &mut out.rew,
        next_obs: &mut out.next,
        terminated: &mut out.term,
        truncated: &mut out.trunc,
        indices: &mut out.idx,
    })
    .unwrap();
    out.obs.copy_from_slice(&bytes[1..1 + b * flen]);
    for r in 0..b {
        out.check_row(r, flen);
    }
}

#[test]
fn f32_frames_round_trip() {
    let ring = ReplayRing::new(8, &[3], ObsDtype::F32, 2, 3).unwrap();
    let mut lane = Lane::new();
    for t in 0..5 {
        let v = t as f32;
        let batch = Batch {
            obs: &[v, v + 0.25, v + 0.5],
            actions: &[v, -v],
            rewards: &[v],
            terminated: &[false],
            truncated: &[t == 4],
            next_obs: &[v + 1.0, v + 1.25, v + 1.5],
        };
        ring.add_batch(&mut lane, &batch).unwrap();
    }
    let b = 4;
    let (mut o, mut a, mut r, mut n) = (vec![0f32; 3 * b], vec![0f32; 2 * b], vec![0f32; b], vec![0f32; 3 * b]);
    let (mut te, mut tr, mut ix) = (vec![false; b], vec![false; b], vec![0i64; b]);
    ring.sample_into(&mut SampleOut {
        obs: &mut o,
        actions: &mut a,
        rewards: &mut r,
        next_obs: &mut n,
        terminated: &mut te,
        truncated: &mut tr,
        indices: &mut ix,
    })
    .unwrap();
    for i in 0..b {
        let v = r[i];
        assert_eq!(&o[3 * i..3 * i + 3], &[v, v + 0.25, v + 0.5]);
        assert_eq!(&n[3 * i..3 * i + 3], &[v + 1.0, v + 1.25, v + 1.5]);
        assert_eq!((a[2 * i], a[2 * i + 1], tr[i]), (v, -v, v == 4.0));
    }
}

#[test]
fn batches_gathered_on_two_threads() {
    // Under Miri the two-thread (rayon) gather starts at 1 KiB: 16 rows of 2 x 64 bytes.
    // Normally it starts at 1 MiB: 16 rows of 2 x 32 KiB.
    let flen = if cfg!(miri) { 64 } else { 32 * 1024 };
    let ring = ReplayRing::new(40, &[flen], ObsDtype::U8, 3, 4).unwrap();
    let mut lane = Lane::new();
    for t in 0..6 {
        insert_step(&ring, &mut lane, 0, 4, t, flen);
    }
    sample_check(&ring, 16, flen);
}

#[test]
fn writers_and_a_sampler_on_real_threads() {
    // A tiny ring that the two writers lap while the sampler reads.
    let (cap, steps, flen) = (9, if cfg!(miri) { 12 } else { 2000 }, 19);
    let ring = Arc::new(ReplayRing::new(cap, &[flen], ObsDtype::U8, 3, 5).unwrap());
    let done = Arc::new(AtomicBool::new(false));
    let writers: Vec<_> = (0..2u64)
        .map(|w| {
            let ring = ring.clone();
            std::thread::spawn(move || {
                let mut lane = Lane::new();
                for t in 0..steps {
                    insert_step(&ring, &mut lane, w, 2, t, flen);
                }
            })
        })
        .collect();
    let sampler = {
        let (ring, done) = (ring.clone(), done.clone());
        std::thread::spawn(move || {
            let mut out = Out::new(2, flen);
            let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(6);
            let mut rows = 0;
            while !done.load(Ordering::Acquire) {
                if ring.is_empty() {
                    std::thread::yield_now();
                    continue;
                }
                match ring.sample_with(&mut rng, &mut out.view()) {
                    Ok(()) => {
                        out.check_row(0, flen);
                        out.check_row(1, flen);
                        rows += 2;
                    }
                    // Both are transient while writers lap a ring this small: Starved (every
                    // draw hit a slot being rewritten) and Empty (`len()` reads 0 for a moment
                    // when one writer has accounted for evicting transitions that their writer
                    // has not yet accounted for writing; found by Miri, see ReplayError::Empty).
                    Err(dirl_replay::ReplayError::Starved(_) | dirl_replay::ReplayError::Empty) => {}
                    Err(e) => panic!("{e}"),
                }
            }
            rows
        })
    };
    for w in writers {
        w.join().unwrap();
    }
    done.store(true, Ordering::Release);
    sampler.join().unwrap();
    sample_check(&ring, 8, flen);
}

#[test]
fn save_and_load_round_trip() {
    // Under Miri this needs -Zmiri-disable-isolation (the file system).
    let flen = 11;
    let ring = ReplayRing::new(6, &[flen], ObsDtype::U8, 3, 7).unwrap();
    let mut lane = Lane::new();
    for t in 0..4 {
        insert_step(&ring, &mut lane, 0, 2, t, flen);
    }
    // Unique even when Miri runs several seeds of this process at once.
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos();
    let unique = format!("{}-{nanos}-{:p}", std::process::id(), &ring);
    let dir = std::env::temp_dir().join(format!("dirl-replay-miri-{unique}"));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("ring.bin");
    ring.save(&path).unwrap();
    let back = ReplayRing::load(&path).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    let (a, b) = (sample_check(&ring, 4, flen), sample_check(&back, 4, flen));
    assert_eq!((a.idx, a.obs), (b.idx, b.obs));
}
