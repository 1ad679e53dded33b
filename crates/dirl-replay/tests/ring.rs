#![cfg(not(loom))]
mod common;

use common::*;
use dirl_replay::{Batch, Lane, ObsDtype, ReplayError, ReplayRing, SampleOut};
use rand::SeedableRng;

#[test]
fn stores_each_observation_once() {
    // 4 envs, 6 steps each: frames = transitions + episode starts.
    let flen = 75; // not a multiple of 8: exercises the partial last word
    let ring = ReplayRing::new(1000, &[3, 5, 5], ObsDtype::U8, 3, 0).unwrap();
    let mut lane = Lane::new();
    for t in 0..6 {
        insert_step(&ring, &mut lane, 0, 4, t, flen);
    }
    assert_eq!(ring.len(), 24);
    let starts: u64 = (0..4).map(|e| 6u64.div_ceil(ep_len(e))).sum();
    assert_eq!(ring.slots_written(), 24 + starts);
    sample_check(&ring, 500, flen);
}

#[test]
fn truncation_bootstraps_from_true_final_obs_termination_does_not() {
    // The SB3 optimize_memory_usage / CleanRL bug: at a truncation the next slot holds the
    // reset observation; the ring must return the true final observation instead.
    let ring = ReplayRing::new(64, &[2], ObsDtype::F32, 3, 1).unwrap();
    let mut lane = Lane::new();
    let mut add = |obs: f32, next: f32, term: bool, trunc: bool| {
        ring.add_batch(
            &mut lane,
            &Batch {
                obs: &[obs, obs],
                actions: &[obs; 3],
                rewards: &[obs],
                terminated: &[term],
                truncated: &[trunc],
                next_obs: &[next, next],
            },
        )
        .unwrap();
    };
    add(0.0, 1.0, false, false);
    add(1.0, 2.0, false, true); // truncated: final obs 2, reset obs 10 follows
    add(10.0, 11.0, false, false);
    add(11.0, 12.0, true, false); // terminated: final obs 12, reset obs 20 follows
    add(20.0, 21.0, false, false);
    let b = 200;
    let (mut o, mut a, mut r, mut n) = (vec![0f32; 2 * b], vec![0f32; 3 * b], vec![0f32; b], vec![0f32; 2 * b]);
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
    let mut seen = std::collections::BTreeSet::new();
    for i in 0..b {
        let key = r[i];
        seen.insert(key as i32);
        let want = match key as i32 {
            0 => (1.0, false, false),
            1 => (2.0, false, true),
            10 => (11.0, false, false),
            11 => (12.0, true, false),
            20 => (21.0, false, false),
            k => panic!("unknown transition {k}"),
        };
        assert_eq!(o[2 * i], key, "obs");
        assert_eq!((n[2 * i], te[i], tr[i]), want, "transition {key}");
        assert_eq!(n[2 * i + 1], n[2 * i]);
    }
    assert_eq!(seen.len(), 5, "all five transitions are drawn");
}

#[test]
fn wraps_around_correctly() {
    let flen = 16;
    for cap in [7usize, 16, 33, 101] {
        let ring = ReplayRing::new(cap, &[16], ObsDtype::U8, 3, cap as u64).unwrap();
        let mut lane = Lane::new();
        for t in 0..200 {
            insert_step(&ring, &mut lane, 0, 3, t, flen);
            let out = sample_check(&ring, 64, flen);
            // Everything sampled is among the newest `cap` slots.
            for r in 0..64 {
                let t_row = out.act[r * 3 + 2] as u64;
                assert!(t + 1 - t_row <= cap as u64, "stale transition t{t_row} at t{t}");
            }
            assert!(ring.len() <= cap);
        }
    }
}

#[test]
fn fresh_lanes_are_correct_just_bigger() {
    let flen = 24;
    let ring = ReplayRing::new(50, &[24], ObsDtype::U8, 3, 3).unwrap();
    for t in 0..100 {
        insert_step(&ring, &mut Lane::new(), 0, 2, t, flen);
        sample_check(&ring, 32, flen);
    }
}

#[test]
fn sampling_is_uniform_and_deterministic() {
    let ring = |seed| {
        let r = ReplayRing::new(100, &[8], ObsDtype::U8, 3, seed).unwrap();
        let mut lane = Lane::new();
        for t in 0..10 {
            insert_step(&r, &mut lane, 0, 5, t, 8);
        }
        r
    };
    let (a, b) = (ring(5), ring(5));
    let (oa, ob) = (sample_check(&a, 4000, 8), sample_check(&b, 4000, 8));
    assert_eq!(oa.idx, ob.idx);
    assert_eq!(oa.obs, ob.obs);
    let oc = sample_check(&ring(6), 4000, 8);
    assert_ne!(oa.idx, oc.idx);
    // 50 transitions, 4000 draws: each about 80 times; ghosts are never drawn.
    let mut counts = std::collections::HashMap::new();
    for r in 0..4000 {
        *counts.entry((oa.act[r * 3 + 1] as u64, oa.act[r * 3 + 2] as u64)).or_insert(0) += 1;
    }
    assert_eq!(counts.len(), 50);
    assert!(counts.values().all(|&c| (40..130).contains(&c)), "{counts:?}");
    // The caller's generator works too.
    let mut out = Out::new(10, 8);
    a.sample_with(&mut rand_chacha::ChaCha8Rng::seed_from_u64(1), &mut out.view()).unwrap();
}

#[test]
fn save_and_load_round_trip() {
    let flen = 75;
    let ring = ReplayRing::new(40, &[3, 5, 5], ObsDtype::U8, 3, 9).unwrap();
    let mut lane = Lane::new();
    for t in 0..30 {
        insert_step(&ring, &mut lane, 0, 2, t, flen);
    }
    let dir = std::env::temp_dir().join(format!("dirl-replay-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("ring.bin");
    ring.save(&path).unwrap();
    let back = ReplayRing::load(&path).unwrap();
    assert_eq!((back.len(), back.capacity(), back.obs_shape()), (ring.len(), 40, &[3usize, 5, 5][..]));
    // Same generator state: the same samples.
    let (a, b) = (sample_check(&ring, 300, flen), sample_check(&back, 300, flen));
    assert_eq!((a.idx, a.obs, a.next), (b.idx, b.obs, b.next));
    // Inserting after load keeps working.
    let mut lane2 = Lane::new();
    for t in 30..60 {
        insert_step(&back, &mut lane2, 0, 2, t, flen);
        sample_check(&back, 50, flen);
    }
    std::fs::write(dir.join("bad.bin"), b"not a ring").unwrap();
    assert!(matches!(ReplayRing::load(dir.join("bad.bin")), Err(ReplayError::Format(_))));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_partly_filled_ring_saves_only_what_it_holds() {
    let flen = 75;
    let (big, small) = (ReplayRing::new(1000, &[3, 5, 5], ObsDtype::U8, 3, 4).unwrap(), ReplayRing::new(1000, &[3, 5, 5], ObsDtype::U8, 3, 4).unwrap());
    let (mut la, mut lb) = (Lane::new(), Lane::new());
    for t in 0..400 {
        insert_step(&big, &mut la, 0, 2, t, flen); // 800 transitions
    }
    for t in 0..10 {
        insert_step(&small, &mut lb, 0, 2, t, flen); // 20 transitions
    }
    let dir = std::env::temp_dir().join(format!("dirl-replay-partial-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (pb, ps) = (dir.join("big.bin"), dir.join("small.bin"));
    big.save(&pb).unwrap();
    small.save(&ps).unwrap();
    let (nb, ns) = (std::fs::metadata(&pb).unwrap().len(), std::fs::metadata(&ps).unwrap().len());
    assert!(ns * 10 < nb, "a 2 % full ring wrote {ns} bytes, a 80 % full one {nb}");
    let back = ReplayRing::load(&ps).unwrap();
    assert_eq!(back.len(), small.len());
    let (a, b) = (sample_check(&small, 200, flen), sample_check(&back, 200, flen));
    assert_eq!((a.idx, a.obs, a.next), (b.idx, b.obs, b.next));
    // A file cut anywhere is refused, never half loaded.
    let bytes = std::fs::read(&ps).unwrap();
    for cut in [bytes.len() - 1, bytes.len() / 2, 100] {
        std::fs::write(dir.join("cut.bin"), &bytes[..cut]).unwrap();
        assert!(ReplayRing::load(dir.join("cut.bin")).is_err(), "cut at {cut}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let ring = ReplayRing::new(4, &[2], ObsDtype::F32, 3, 0).unwrap();
    let mut lane = Lane::new();
    let ok = Batch {
        obs: &[0.0f32; 4],
        actions: &[0.0; 6],
        rewards: &[0.0; 2],
        terminated: &[false; 2],
        truncated: &[false; 2],
        next_obs: &[0.0; 4],
    };
    let e = ring.add_batch(&mut lane, &Batch { obs: &[0.0; 3], ..ok }).unwrap_err();
    assert!(e.to_string().contains("obs has shape"), "{e}");
    let e = ring.add_batch(&mut lane, &Batch { actions: &[0.0; 4], ..ok }).unwrap_err();
    assert!(e.to_string().contains("actions"), "{e}");
    let img = [0u8; 4];
    let e = ring
        .add_batch(&mut lane, &Batch { obs: &img, next_obs: &img, ..Batch { obs: &[0u8; 0], next_obs: &[0u8; 0], ..as_u8_batch(&ok) } })
        .unwrap_err();
    assert!(matches!(e, ReplayError::Dtype { .. }), "{e}");
    // 3 envs need 3 transitions + 3 ghost frames > 4 slots.
    let big = Batch {
        obs: &[0.0f32; 6],
        actions: &[0.0; 9],
        rewards: &[0.0; 3],
        terminated: &[false; 3],
        truncated: &[false; 3],
        next_obs: &[0.0; 6],
    };
    assert!(matches!(ring.add_batch(&mut lane, &big), Err(ReplayError::BatchTooLarge { .. })));
    let mut out = Out::new(2, 8);
    let empty = ReplayRing::new(4, &[8], ObsDtype::U8, 3, 0).unwrap();
    assert!(matches!(empty.sample_into(&mut out.view()), Err(ReplayError::Empty)));
    assert!(ReplayRing::new(1, &[2], ObsDtype::F32, 3, 0).is_err());
    assert!(ReplayRing::new(8, &[0], ObsDtype::F32, 3, 0).is_err());
}

fn as_u8_batch<'a>(b: &Batch<'a, f32>) -> Batch<'a, u8> {
    Batch { obs: &[], actions: b.actions, rewards: b.rewards, terminated: b.terminated, truncated: b.truncated, next_obs: &[] }
}

#[test]
fn image_ring_memory_is_one_copy_per_observation() {
    // 100,000 transitions of 3x64x64 u8: 1.23 GB of frames plus 40 bytes a slot (sequence
    // number and metadata), each slot padded to whole 64-byte cache lines, plus at most one
    // line to align the first slot.
    let frame = 3 * 64 * 64usize;
    let slots = 100_000usize;
    let per_slot = (frame + 5 * 8).next_multiple_of(64);
    assert!((per_slot * slots + 64) as f64 <= 1.3e9);
    let ring = ReplayRing::new(1000, &[3, 64, 64], ObsDtype::U8, 3, 0).unwrap();
    assert_eq!(ring.memory_bytes(), 1000 * per_slot + 64);
}

#[test]
fn large_batches_gathered_on_two_threads_are_right_and_deterministic() {
    // 300 rows of two 4 KiB frames (2.4 MB) take the parallel gather path; a frame length
    // that is not a multiple of 8 exercises the partial last word there too.
    let flen = 4099;
    let ring = |seed| {
        let r = ReplayRing::new(400, &[flen], ObsDtype::U8, 3, seed).unwrap();
        let mut lane = Lane::new();
        for t in 0..60 {
            insert_step(&r, &mut lane, 0, 8, t, flen);
        }
        r
    };
    let (a, b) = (ring(11), ring(11));
    let (oa, ob) = (sample_check(&a, 300, flen), sample_check(&b, 300, flen));
    assert_eq!(oa.idx, ob.idx);
    assert_eq!(oa.obs, ob.obs);
}
