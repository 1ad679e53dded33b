#![cfg(loom)]
//! Model checking of the insert/sample protocol with loom: every interleaving (up to a
//! preemption bound) of writers and a sampler, on a tiny ring that wraps, must only ever
//! yield transitions exactly as inserted. Run with `scripts/test-loom.sh`.
use dirl_replay::{Batch, Lane, ObsDtype, ReplayError, ReplayRing, SampleOut};
use loom::sync::Arc;

// Frames of 2 f32 = 1 word, so a slot is 4 words (with action_dim 1: 3 metadata words).
// Transition key k (writer w, step t) has obs [k, k], next_obs [k + 0.5, k + 0.5], action k,
// reward k: a torn or mismatched read shows up as a mismatch.
fn key(w: u32, t: u32) -> f32 {
    (w * 10 + t) as f32
}

fn insert(ring: &ReplayRing, lane: &mut Lane, w: u32, t: u32, done: bool) {
    let k = key(w, t);
    let (o, n) = ([k, k + 100.0], [k + 0.5, k + 100.5]);
    ring.add_batch(
        lane,
        &Batch { obs: &o, actions: &[k], rewards: &[k], terminated: &[done], truncated: &[false], next_obs: &n },
    )
    .unwrap();
}

fn check_sample(ring: &ReplayRing) {
    let (mut o, mut a, mut r, mut n) = ([0f32; 2], [0f32; 1], [0f32; 1], [0f32; 2]);
    let (mut te, mut tr, mut ix) = ([false; 1], [false; 1], [0i64; 1]);
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(3);
    let res = ring.sample_with(
        &mut rng,
        &mut SampleOut {
            obs: &mut o,
            actions: &mut a,
            rewards: &mut r,
            next_obs: &mut n,
            terminated: &mut te,
            truncated: &mut tr,
            indices: &mut ix,
        },
    );
    match res {
        Ok(()) => {
            let k = r[0];
            assert_eq!(a[0], k, "action of another transition");
            assert_eq!(o, [k, k + 100.0], "obs of another transition or torn");
            assert_eq!(n, [k + 0.5, k + 100.5], "next_obs of another transition or torn");
        }
        Err(ReplayError::Empty) | Err(ReplayError::Starved(_)) => {}
        Err(e) => panic!("{e}"),
    }
}

fn builder() -> loom::model::Builder {
    let mut b = loom::model::Builder::new();
    b.preemption_bound = Some(2);
    b.max_branches = 100_000;
    b
}

#[test]
fn one_writer_one_sampler_wraps() {
    builder().check(|| {
        // 3 slots; each insert with a fresh episode takes a ghost + a transition slot.
        let ring = Arc::new(ReplayRing::new(3, &[2], ObsDtype::F32, 1, 0).unwrap());
        let r2 = ring.clone();
        let w = loom::thread::spawn(move || {
            let mut lane = Lane::new();
            insert(&r2, &mut lane, 0, 0, true);
            insert(&r2, &mut lane, 0, 1, true);
        });
        check_sample(&ring);
        w.join().unwrap();
        check_sample(&ring);
    });
}

#[test]
fn two_writers_one_sampler() {
    builder().check(|| {
        let ring = Arc::new(ReplayRing::new(4, &[2], ObsDtype::F32, 1, 0).unwrap());
        let hs: Vec<_> = (0..2)
            .map(|w| {
                let r = ring.clone();
                loom::thread::spawn(move || insert(&r, &mut Lane::new(), w, 0, true))
            })
            .collect();
        check_sample(&ring);
        for h in hs {
            h.join().unwrap();
        }
        assert_eq!(ring.len(), 2);
        check_sample(&ring);
    });
}
