//! Deterministic synthetic env streams whose every observation can be recomputed from the
//! transition it belongs to, so a sampled row can be checked without shared state.
#![allow(dead_code)]

use dirl_replay::{Batch, Lane, ReplayRing, SampleOut};

pub const RESET: u64 = 1;
pub const STEP: u64 = 2;

/// Identity of a frame: reset obs of episode `t` or obs after step `t` of env `e` of writer `w`.
pub fn frame_id(kind: u64, w: u64, e: u64, t: u64) -> u64 {
    (kind << 60) | (w << 48) | (e << 32) | t
}

fn splitmix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// The bytes of frame `id` (first 8 bytes: the id; every byte depends on the id).
pub fn frame_bytes(id: u64, len: usize, out: &mut [u8]) {
    for (i, b) in out[..len].iter_mut().enumerate() {
        *b = if i < 8 { id.to_le_bytes()[i] } else { splitmix(id ^ ((i as u64) << 40)) as u8 };
    }
}

/// Episode length of env `e`: episodes end at `t % len == len - 1`, odd episodes by
/// termination, even ones by truncation.
pub fn ep_len(e: u64) -> u64 {
    2 + e % 5
}

/// (obs id, next_obs id, terminated, truncated) of step `t` of env `e` of writer `w`.
pub fn expected(w: u64, e: u64, t: u64) -> (u64, u64, bool, bool) {
    let l = ep_len(e);
    let pos = t % l;
    let ep = t / l;
    let obs = if pos == 0 { frame_id(RESET, w, e, ep) } else { frame_id(STEP, w, e, t - 1) };
    let next = frame_id(STEP, w, e, t);
    let done = pos == l - 1;
    (obs, next, done && !ep.is_multiple_of(2), done && ep.is_multiple_of(2))
}

/// Inserts step `t` of all `n` envs of writer `w` (u8 frames of `flen` bytes).
pub fn insert_step(ring: &ReplayRing, lane: &mut Lane, w: u64, n: usize, t: u64, flen: usize) {
    let mut obs = vec![0u8; n * flen];
    let mut next = vec![0u8; n * flen];
    let mut act = vec![0f32; n * 3];
    let mut rew = vec![0f32; n];
    let mut term = vec![false; n];
    let mut trunc = vec![false; n];
    for e in 0..n {
        let (o, x, te, tr) = expected(w, e as u64, t);
        frame_bytes(o, flen, &mut obs[e * flen..]);
        frame_bytes(x, flen, &mut next[e * flen..]);
        act[e * 3] = w as f32;
        act[e * 3 + 1] = e as f32;
        act[e * 3 + 2] = t as f32;
        rew[e] = -(t as f32);
        term[e] = te;
        trunc[e] = tr;
    }
    let b = Batch { obs: &obs, actions: &act, rewards: &rew, terminated: &term, truncated: &trunc, next_obs: &next };
    ring.add_batch(lane, &b).unwrap();
}

/// Output buffers for `b` rows of `flen`-byte frames.
pub struct Out {
    pub obs: Vec<u8>,
    pub next: Vec<u8>,
    pub act: Vec<f32>,
    pub rew: Vec<f32>,
    pub term: Vec<bool>,
    pub trunc: Vec<bool>,
    pub idx: Vec<i64>,
}

impl Out {
    pub fn new(b: usize, flen: usize) -> Self {
        Out {
            obs: vec![0; b * flen],
            next: vec![0; b * flen],
            act: vec![0.0; b * 3],
            rew: vec![0.0; b],
            term: vec![false; b],
            trunc: vec![false; b],
            idx: vec![0; b],
        }
    }
    pub fn view(&mut self) -> SampleOut<'_, u8> {
        SampleOut {
            obs: &mut self.obs,
            actions: &mut self.act,
            rewards: &mut self.rew,
            next_obs: &mut self.next,
            terminated: &mut self.term,
            truncated: &mut self.trunc,
            indices: &mut self.idx,
        }
    }
    /// Panics unless row `r` is exactly a transition that was inserted, with its own
    /// obs and next_obs. Returns (w, e, t).
    pub fn check_row(&self, r: usize, flen: usize) -> (u64, u64, u64) {
        let (w, e, t) = (self.act[r * 3] as u64, self.act[r * 3 + 1] as u64, self.act[r * 3 + 2] as u64);
        assert_eq!(self.rew[r], -(t as f32), "row {r}: reward does not belong to its action");
        let (o, x, te, tr) = expected(w, e, t);
        let mut want = vec![0u8; flen];
        frame_bytes(o, flen, &mut want);
        assert!(self.obs[r * flen..(r + 1) * flen] == want[..], "row {r} (w{w} e{e} t{t}): wrong obs");
        frame_bytes(x, flen, &mut want);
        assert!(self.next[r * flen..(r + 1) * flen] == want[..], "row {r} (w{w} e{e} t{t}): wrong next_obs");
        assert_eq!((self.term[r], self.trunc[r]), (te, tr), "row {r}: wrong flags");
        (w, e, t)
    }
}

/// Samples `b` rows into a fresh `Out` and checks each against the stream that produced it.
pub fn sample_check(ring: &ReplayRing, b: usize, flen: usize) -> Out {
    let mut out = Out::new(b, flen);
    ring.sample_into(&mut out.view()).unwrap();
    for r in 0..b {
        out.check_row(r, flen);
    }
    out
}
