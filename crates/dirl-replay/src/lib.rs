//! A fixed-capacity, lock-free replay ring of transitions for off-policy RL (issue 4).
//!
//! Collection (env stepping, inference) and learning run on different cores at once: writers
//! insert with one atomic `fetch_add` and per-slot sequence numbers, samplers gather with
//! seqlock reads and retry, and neither ever waits for the other. Slot storage is a flat
//! array of `AtomicU64` words, so torn reads are impossible to *use* (they are detected and
//! redrawn) and are not undefined behaviour either (Miri-friendly). The crate's only `unsafe`
//! is two hints, to the hardware and to the kernel, neither of which changes what memory
//! holds: the gather's prefetch instruction (x86-64) and `madvise(MADV_HUGEPAGE)` on the
//! storage (Linux); both are compiled out under Miri and loom.
//!
//! # Layout: each observation stored once
//!
//! The ring is an array of `capacity` slots. A slot holds one *frame* (one observation, as
//! `u64` words) plus a few words of metadata, and is either
//!
//! * a **transition** slot: its frame is the transition's `next_obs`; the metadata hold the
//!   action, the reward, `terminated`, `truncated`, and `obs_ptr`, the absolute index of the
//!   slot whose frame is the transition's `obs`; or
//! * a **ghost** slot: a frame only, the `obs` of a transition whose `obs` is not the previous
//!   step's `next_obs` (the first step of an episode, or a new writer).
//!
//! Insertion of one step of `N` envs, given a [`Lane`] (the writer's memory of where env `e`'s
//! last `next_obs` went): for each env, if that slot still holds exactly `obs[e]` (compared
//! byte for byte under the slot's sequence number), the new transition's `obs_ptr` points at
//! it; otherwise a ghost frame with `obs[e]` is written first, just before the transition. So
//! consecutive steps of an episode share frames: `next_obs` of step `t` *is* `obs` of step
//! `t + 1`, and the ring stores one frame per transition plus one per episode start.
//!
//! Episode ends, with gymnasium's NEXT_STEP auto-reset: the step that ends an episode is
//! inserted with its **true final observation** as `next_obs` (the one the env returns with
//! `terminated`/`truncated`; the reset observation only comes with the following step).
//! That frame is stored as the transition's own frame, and the lane forgets the env, so the
//! next episode's first `obs` (the reset observation) gets a ghost frame and never overwrites
//! or replaces the final one. `sample` returns `terminated` (no bootstrap) and `truncated`
//! separately: a truncated transition bootstraps from its true final observation. (SB3's
//! `optimize_memory_usage` took `next_obs` from the following slot, the reset observation;
//! the tests check exactly this case.)
//!
//! Pointers always go backwards (`obs_ptr < own index`), so a transition is complete the
//! moment it is published. Wrap-around: a transition stays sampleable while both its own slot
//! and its `obs_ptr` slot still hold the indices it was written with; when the writer
//! overwrites the older one (`obs_ptr`) first, the transition is dead until its own slot is
//! overwritten too, at most about `N` slots later, and `sample` skips it.
//!
//! # Concurrency protocol
//!
//! * `cursor: AtomicU64` hands out absolute indices; a batch reserves its `N + ghosts` slots
//!   with one `fetch_add`. Absolute index `a` lives in slot `a % capacity`.
//! * `seq[slot]` (the slot's first word, in the cache line of its metadata): `0` never
//!   written, `2a + 1` being written with index `a`, `2a + 2` holds index `a`. The writer of `a` waits until the slot holds `a - capacity` (it only ever
//!   waits for a writer one full lap behind, never for a reader), stores `2a + 1`, issues a
//!   release fence, writes the words (relaxed atomic stores), then stores `2a + 2` (release).
//! * A reader loads `seq` (acquire), copies the words (relaxed), issues an acquire fence and
//!   re-reads `seq`; the copy is used only if both reads give the same even value — for the
//!   transition slot and for its `obs_ptr` slot, which must hold exactly `obs_ptr`.
//! * Sampling draws slot positions uniformly in `0..min(cursor, capacity)` and rejects
//!   ghosts, slots being written and dead transitions, drawing again: a uniform draw over
//!   the complete transitions, with replacement.
//! * `live` (what `len()` reports) is updated once a batch by its net change; it is signed
//!   because a writer may account for evicting transitions before their own writer has
//!   accounted for writing them (`len()` clamps at 0).
//!
//! # Sampling speed
//!
//! All `B` positions are drawn first (into the `indices` output: nothing is allocated), then
//! gathered in one pass, then rejected rows are redrawn one by one in row order. The gather
//! is software-pipelined: while row `r` is copied, the lines of row `r + 4`'s two frames and
//! the first line of row `r + 8`'s slot (its `obs_ptr`, needed to find the `obs` frame) are
//! prefetched, so that a row's ~20 cache misses (128-float features) overlap with the copies
//! before it instead of stalling them; prefetches, unlike loads, do not hold up the copies
//! behind them. Each row is copied once, straight into the output, and validated by
//! re-reading the two sequence numbers (no second pass over the data). Copies go word to
//! word with relaxed atomic loads (eight at a time, on fixed-size arrays), which do not
//! vectorise: one core then copies slower than `memcpy`, so batches of at least 1 MiB of
//! frames are split in halves gathered on two threads with `rayon::join` (the global rayon
//! pool; `RAYON_NUM_THREADS` applies). Small batches stay on the calling thread: waking a
//! pool thread costs more than it saves there. The storage asks for transparent huge pages
//! (one TLB entry for 2 MiB, where random slot reads would otherwise miss the TLB nearly
//! every time). Slots start on cache lines and are padded to whole lines (a 128-float slot
//! is 552 bytes of words, 576 with the padding: 9 lines where an unaligned one spans 9.6 on
//! average), so that a read brings no line it does not use and neighbouring slots never
//! share one; the write cursor and `live` sit on cache lines of their own
//! (`crossbeam_utils::CachePadded`), away from the read-mostly fields every insert and
//! every gathered row reads.
//!
//! The protocol is model-checked with loom (`tests/loom.rs`, `scripts/test-loom.sh`) and
//! stress-tested with real threads (`tests/stress.rs`).
//!
//! # Determinism
//!
//! [`ReplayRing::sample_into`] draws with the ring's ChaCha8 generator seeded from `seed`
//! (its state is saved by [`ReplayRing::save`]); [`ReplayRing::sample_with`] takes the
//! caller's generator. Given the seed and the same inserts, samples are identical as long as
//! nothing is inserted during a `sample` call.
//!
//! # File format (`save` / `load`)
//!
//! Little-endian: `b"DIRLRING"`, `u32` version (2), `u8` dtype (1 = uint8, 2 = float32),
//! `u64` capacity, action_dim, seed, ndim, `ndim` x `u64` shape, the generator (`[u8; 32]`
//! seed, `u64` stream, `u128` word position), `u64` cursor, `u64` len, then per slot its
//! `u64` sequence number and, unless that is 0 (never written), its words (metadata then
//! frame, frame bytes in native order).
//!
//! # Example
//!
//! ```
//! use dirl_replay::{Batch, Lane, ObsDtype, ReplayRing, SampleOut};
//! let ring = ReplayRing::new(1000, &[4], ObsDtype::F32, 3, 7).unwrap();
//! let mut lane = Lane::new();
//! // two envs, one step: obs, action, reward, terminated, truncated, next_obs
//! let obs = [0.0f32; 8];
//! let next = [1.0f32; 8];
//! ring.add_batch(&mut lane, &Batch {
//!     obs: &obs, actions: &[0.1; 6], rewards: &[1.0, 2.0],
//!     terminated: &[false, true], truncated: &[false, false], next_obs: &next,
//! }).unwrap();
//! assert_eq!(ring.len(), 2);
//! let (mut o, mut a, mut r, mut no) = (vec![0f32; 16 * 4], vec![0f32; 16 * 3], vec![0f32; 16], vec![0f32; 16 * 4]);
//! let (mut te, mut tr, mut ix) = (vec![false; 16], vec![false; 16], vec![0i64; 16]);
//! ring.sample_into(&mut SampleOut {
//!     obs: &mut o, actions: &mut a, rewards: &mut r, next_obs: &mut no,
//!     terminated: &mut te, truncated: &mut tr, indices: &mut ix,
//! }).unwrap();
//! assert!(r.iter().zip(&te).all(|(&r, &t)| t == (r == 2.0)));
//! ```
#![deny(unsafe_code)]

mod error;
mod io;
mod ring;
mod sync;

/// Re-exported for callers that build observation slices from bytes.
pub use bytemuck;
pub use error::{ReplayError, Result, shape_str};
pub use ring::{Batch, Inserted, Lane, ObsDtype, ObsElement, ReplayRing, SampleOut};
