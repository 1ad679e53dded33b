//! The ring itself: slots, the per-slot sequence protocol, insertion and sampling.

use std::sync::Mutex;

use crossbeam_utils::CachePadded;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{ReplayError, Result, shape_str};
use crate::sync::{AtomicI64, AtomicU64, Ordering, backoff, fence};

/// Element type of the stored observations.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ObsDtype {
    U8,
    F32,
}

impl ObsDtype {
    /// numpy's name of the dtype.
    pub fn name(self) -> &'static str {
        match self {
            ObsDtype::U8 => "uint8",
            ObsDtype::F32 => "float32",
        }
    }
    /// Parses numpy's name (`"uint8"`, `"float32"`).
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "uint8" | "u1" => Some(ObsDtype::U8),
            "float32" | "f4" => Some(ObsDtype::F32),
            _ => None,
        }
    }
    /// Bytes per element.
    pub fn size(self) -> usize {
        match self {
            ObsDtype::U8 => 1,
            ObsDtype::F32 => 4,
        }
    }
    pub(crate) fn code(self) -> u8 {
        match self {
            ObsDtype::U8 => 1,
            ObsDtype::F32 => 2,
        }
    }
    pub(crate) fn from_code(c: u8) -> Option<Self> {
        match c {
            1 => Some(ObsDtype::U8),
            2 => Some(ObsDtype::F32),
            _ => None,
        }
    }
}

/// Rust element types that observations can have: `u8` (images) and `f32` (features).
pub trait ObsElement: bytemuck::Pod + Send + Sync {
    const DTYPE: ObsDtype;
}
impl ObsElement for u8 {
    const DTYPE: ObsDtype = ObsDtype::U8;
}
impl ObsElement for f32 {
    const DTYPE: ObsDtype = ObsDtype::F32;
}

/// One step of `N` environments, each slice with a leading `N` (row-major, C order).
#[derive(Clone, Copy, Debug)]
pub struct Batch<'a, T> {
    /// `N * prod(obs_shape)` observations the actions were taken in.
    pub obs: &'a [T],
    /// `N * action_dim` actions.
    pub actions: &'a [f32],
    /// `N` rewards.
    pub rewards: &'a [f32],
    /// `N` flags: the episode ended in a terminal state (no bootstrapping).
    pub terminated: &'a [bool],
    /// `N` flags: the episode was cut (time limit); `next_obs` is its true final observation.
    pub truncated: &'a [bool],
    /// `N * prod(obs_shape)` observations after the step (the final one at an episode end).
    pub next_obs: &'a [T],
}

/// Preallocated output buffers of [`ReplayRing::sample_into`]; the batch size `B` is
/// `rewards.len()`, the other slices must have the matching lengths.
#[derive(Debug)]
pub struct SampleOut<'a, T> {
    pub obs: &'a mut [T],
    pub actions: &'a mut [f32],
    pub rewards: &'a mut [f32],
    pub next_obs: &'a mut [T],
    pub terminated: &'a mut [bool],
    pub truncated: &'a mut [bool],
    /// The ring slot (`0..capacity`) of each sampled transition.
    pub indices: &'a mut [i64],
}

impl<T> SampleOut<'_, T> {
    /// Rows `..row` and `row..` as two outputs (to gather them on two threads).
    #[cfg(not(loom))]
    fn split_at(&mut self, row: usize, frame_len: usize, action_dim: usize) -> (SampleOut<'_, T>, SampleOut<'_, T>) {
        let (obs0, obs1) = self.obs.split_at_mut(row * frame_len);
        let (next0, next1) = self.next_obs.split_at_mut(row * frame_len);
        let (act0, act1) = self.actions.split_at_mut(row * action_dim);
        let (rew0, rew1) = self.rewards.split_at_mut(row);
        let (te0, te1) = self.terminated.split_at_mut(row);
        let (tr0, tr1) = self.truncated.split_at_mut(row);
        let (ix0, ix1) = self.indices.split_at_mut(row);
        (
            SampleOut { obs: obs0, actions: act0, rewards: rew0, next_obs: next0, terminated: te0, truncated: tr0, indices: ix0 },
            SampleOut { obs: obs1, actions: act1, rewards: rew1, next_obs: next1, terminated: te1, truncated: tr1, indices: ix1 },
        )
    }
}

/// Per-writer memory of where each env's latest observation is stored, so that the next
/// step of the same env can point at it instead of storing its `obs` a second time.
///
/// Keep one per inserting thread (or per env group): it is what lets the ring store each
/// observation once. A fresh `Lane` (or one whose `N` differs) costs one extra frame per env
/// on its first batch, never correctness: a link is only made after comparing the bytes.
#[derive(Clone, Debug, Default)]
pub struct Lane {
    prev: Vec<Option<u64>>,
    /// Scratch of `add_batch` (the links of the batch being inserted), kept to not allocate.
    link: Vec<Option<u64>>,
}

impl Lane {
    pub fn new() -> Self {
        Self::default()
    }
}

/// What one [`ReplayRing::add_batch`] wrote.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Inserted {
    /// Absolute index (insertion ordinal) of the first slot written.
    pub first_slot: u64,
    /// Slots written: `N` transitions plus `ghosts`.
    pub slots: usize,
    /// Extra frames stored for observations that were not the previous step's `next_obs`
    /// (episode starts, a new lane).
    pub ghosts: usize,
}

// Word 1 of a slot's metadata: reward bits in the low 32 bits, flags above.
const TERMINATED: u64 = 1 << 32;
const TRUNCATED: u64 = 1 << 33;
const IS_TRANSITION: u64 = 1 << 34;
/// Word 0 of a ghost slot (it holds only a frame).
const NO_OBS: u64 = u64::MAX;

/// Rows ahead of the row being copied whose frames are prefetched; the slot lines (which
/// hold `obs_ptr`, needed to find the `obs` frame) are prefetched twice as far ahead.
#[cfg(not(loom))]
const AHEAD: usize = 4;
/// Slots of at most this many words are prefetched line by line; of larger ones (images)
/// only the first line: the hardware prefetcher streams the rest well.
#[cfg(not(loom))]
const PREFETCH_ALL_MAX_WORDS: usize = 512;
/// Slots start on, and are padded to, this many words (64 bytes: a cache line). A slot then
/// covers whole lines: a read brings no line it does not need (an unaligned 128-float slot,
/// 552 bytes, spans 9.6 lines on average; padded to 576 bytes, exactly 9), and writers of
/// neighbouring slots never share a line. 128-float features: sample(256) from 100,000
/// slots 53.3 -> 50.2 us with cold caches; memory +4 % (images +0.2 %).
const SLOT_ALIGN_WORDS: usize = 8;
/// Batches of at least this many frame bytes (obs + next_obs) are gathered on two threads.
/// Under Miri a small batch takes that path too, so that Miri checks it in reasonable time.
#[cfg(not(loom))]
const PARALLEL_MIN_BYTES: usize = if cfg!(miri) { 1 << 10 } else { 1 << 20 };

/// A fixed-capacity, lock-free ring of transitions. See the crate docs for the layout and
/// the protocol.
pub struct ReplayRing {
    obs_shape: Vec<usize>,
    dtype: ObsDtype,
    action_dim: usize,
    capacity: usize,
    frame_elems: usize,
    frame_bytes: usize,

    /// Words of metadata after the sequence number: `obs_ptr`, reward and flags, actions.
    meta_words: usize,
    /// Words a slot holds after its sequence number: `meta_words` + the frame.
    slot_words: usize,
    /// Words from one slot's start to the next: `1 + slot_words`, padded to a multiple of
    /// `SLOT_ALIGN_WORDS`.
    stride: usize,
    /// Index in `data` of slot 0's first word: the first `SLOT_ALIGN_WORDS`-aligned address.
    base: usize,
    /// `capacity * stride` words from `base` on (the up to `SLOT_ALIGN_WORDS` words before it
    /// are unused). Per slot: its sequence number (0 = never written, `2a + 1` = absolute
    /// index `a` being written, `2a + 2` = holds absolute index `a`), then `meta_words` of
    /// metadata, then the frame, then padding. The sequence number shares the slot's
    /// first cache line with the metadata: a reader's first miss brings both, and writers of
    /// neighbouring slots do not share a line of sequence numbers.
    data: Box<[AtomicU64]>,
    /// The only words every writer updates, on cache lines of their own (see `Counters`).
    counters: CachePadded<Counters>,
    seed: u64,
    /// Locked by samplers; padded so that it shares no line with what writers read.
    rng: CachePadded<Mutex<ChaCha8Rng>>,
}

/// The ring's shared counters. Kept apart from the read-mostly fields (`capacity`, `stride`,
/// `data`, ...), which every insert and every row of a gather reads: on a shared line, each
/// writer's `fetch_add` would invalidate them in every other core's cache (two threads
/// inserting batches of 8 feature vectors were slower than one, 0.86x, before).
struct Counters {
    /// Next absolute index to hand out (slots are reserved with one `fetch_add` a batch).
    cursor: AtomicU64,
    /// Transitions (not ghosts) currently stored, updated once a batch. Signed: a writer
    /// may account for the transitions it evicts before their writer accounted for them.
    live: AtomicI64,
}

impl std::fmt::Debug for ReplayRing {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ReplayRing")
            .field("capacity", &self.capacity)
            .field("obs_shape", &self.obs_shape)
            .field("dtype", &self.dtype)
            .field("action_dim", &self.action_dim)
            .field("len", &self.len())
            .finish()
    }
}

/// `n` zeroed words, written (so resident) before they are returned. On Linux the storage is
/// first marked for transparent huge pages (`MADV_HUGEPAGE`): sampling reads random slots all
/// over a ring of tens or hundreds of megabytes, and with 4 KiB pages nearly every slot read
/// is also a TLB miss (numpy marks its large arrays the same way, so SB3's buffers get huge
/// pages too). Best effort: a kernel without THP, or in `never` mode, ignores the advice.
fn alloc_words(n: usize) -> Box<[AtomicU64]> {
    let mut words: Vec<AtomicU64> = Vec::with_capacity(n);
    #[cfg(all(target_os = "linux", not(loom), not(miri)))]
    advise_huge_pages(words.as_ptr().addr(), n * 8);
    words.extend((0..n).map(|_| AtomicU64::new(0)));
    words.into_boxed_slice()
}

/// `madvise(MADV_HUGEPAGE)` on the 2 MiB-aligned part of `[start, start + len)`.
#[cfg(all(target_os = "linux", not(loom), not(miri)))]
fn advise_huge_pages(start: usize, len: usize) {
    const HUGE: usize = 2 << 20;
    let (first, end) = (start.next_multiple_of(HUGE), (start + len) / HUGE * HUGE);
    if first < end {
        // SAFETY: the range lies inside one live allocation of ours, and MADV_HUGEPAGE only
        // tells the kernel how to back it: it never changes the memory's contents or
        // validity. The result is ignored on purpose (advice only).
        #[allow(unsafe_code)]
        unsafe {
            libc::madvise(first as *mut libc::c_void, end - first, libc::MADV_HUGEPAGE)
        };
    }
}

fn words_for(bytes: usize) -> usize {
    bytes.div_ceil(8)
}

#[inline]
fn store_bytes(words: &[AtomicU64], bytes: &[u8]) {
    let mut chunks = bytes.chunks_exact(8);
    for (w, c) in words.iter().zip(&mut chunks) {
        let mut b = [0u8; 8];
        b.copy_from_slice(c);
        w.store(u64::from_ne_bytes(b), Ordering::Relaxed);
    }
    let rem = chunks.remainder();
    if !rem.is_empty() {
        let mut b = [0u8; 8];
        b[..rem.len()].copy_from_slice(rem);
        if let Some(w) = words.get(bytes.len() / 8) {
            w.store(u64::from_ne_bytes(b), Ordering::Relaxed);
        }
    }
}

#[inline]
fn load_bytes(words: &[AtomicU64], out: &mut [u8]) {
    let whole = out.len() / 8 * 8;
    let (head, rem) = out.split_at_mut(whole);
    match bytemuck::try_cast_slice_mut::<u8, u64>(head) {
        // The usual case (numpy's buffers are aligned): word to word, eight at a time on
        // fixed-size arrays, so the loop is a plain run of independent loads and stores with
        // no bounds checks (atomic loads do not vectorise).
        Ok(dst) => {
            let words = &words[..dst.len()];
            let (d8, d_rest) = dst.as_chunks_mut::<8>();
            let (w8, w_rest) = words.as_chunks::<8>();
            for (d, w) in d8.iter_mut().zip(w8) {
                for k in 0..8 {
                    d[k] = w[k].load(Ordering::Relaxed);
                }
            }
            for (d, w) in d_rest.iter_mut().zip(w_rest) {
                *d = w.load(Ordering::Relaxed);
            }
        }
        Err(_) => {
            for (w, c) in words.iter().zip(head.chunks_exact_mut(8)) {
                c.copy_from_slice(&w.load(Ordering::Relaxed).to_ne_bytes());
            }
        }
    }
    if let (false, Some(w)) = (rem.is_empty(), words.get(whole / 8)) {
        let b = w.load(Ordering::Relaxed).to_ne_bytes();
        let k = rem.len();
        rem.copy_from_slice(&b[..k]);
    }
}

/// Asks for every cache line of `words` (a hint only: nothing is read). On x86-64 one
/// prefetch instruction a line, which (unlike a load) does not hold up the copies behind it
/// while the line is on its way; elsewhere a load a line whose value is dropped.
#[cfg(not(loom))]
#[inline(always)]
fn prefetch_lines(words: &[AtomicU64]) {
    #[cfg(all(target_arch = "x86_64", not(miri)))]
    {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        let Some(first) = words.first() else { return };
        let base = first.as_ptr().cast::<i8>().cast_const();
        let skew = base.addr() % 64;
        let lines = (skew + words.len() * 8).div_ceil(64);
        for k in 0..lines {
            // SAFETY: SSE is part of the x86-64 baseline (always enabled), and a prefetch
            // neither reads nor writes memory as far as the program can tell: it cannot
            // fault (whatever the address) and has no effect but on the caches.
            #[allow(unsafe_code)]
            unsafe {
                _mm_prefetch::<_MM_HINT_T0>(base.wrapping_add(k * 64).wrapping_sub(skew))
            };
        }
    }
    #[cfg(not(all(target_arch = "x86_64", not(miri))))]
    {
        let mut acc = 0u64;
        for w in words.iter().step_by(8) {
            acc ^= w.load(Ordering::Relaxed);
        }
        std::hint::black_box(acc);
    }
}

#[inline]
fn eq_bytes(words: &[AtomicU64], bytes: &[u8]) -> bool {
    let mut chunks = bytes.chunks_exact(8);
    for (w, c) in words.iter().zip(&mut chunks) {
        if w.load(Ordering::Relaxed).to_ne_bytes() != c {
            return false;
        }
    }
    let rem = chunks.remainder();
    if rem.is_empty() {
        return true;
    }
    match words.get(bytes.len() / 8) {
        Some(w) => &w.load(Ordering::Relaxed).to_ne_bytes()[..rem.len()] == rem,
        None => false,
    }
}

fn check_len(what: &'static str, got: usize, n: usize, row: &[usize], row_len: usize) -> Result<()> {
    if got == n * row_len {
        Ok(())
    } else {
        Err(ReplayError::Shape {
            what,
            got: format!("{got} elements"),
            expected: format!("{} = {} elements", shape_str(Some(&n.to_string()), row), n * row_len),
        })
    }
}

impl ReplayRing {
    /// A ring of `capacity` slots for observations of `obs_shape` and `dtype`, actions of
    /// `action_dim` floats, sampling seeded with `seed`. All memory is allocated (and
    /// written, so resident) here; nothing is allocated on insert or sample.
    pub fn new(capacity: usize, obs_shape: &[usize], dtype: ObsDtype, action_dim: usize, seed: u64) -> Result<Self> {
        if capacity < 2 {
            return Err(ReplayError::Config(format!("capacity must be at least 2, got {capacity}")));
        }
        if obs_shape.is_empty() || obs_shape.contains(&0) {
            return Err(ReplayError::Config(format!(
                "obs_shape must be non-empty with positive dimensions, got {}",
                shape_str(None, obs_shape)
            )));
        }
        if action_dim == 0 {
            return Err(ReplayError::Config("action_dim must be positive".into()));
        }
        let frame_elems: usize = obs_shape
            .iter()
            .try_fold(1usize, |a, &d| a.checked_mul(d))
            .ok_or_else(|| ReplayError::Config("obs_shape is too large".into()))?;
        let frame_bytes = frame_elems
            .checked_mul(dtype.size())
            .ok_or_else(|| ReplayError::Config("obs_shape is too large".into()))?;
        let frame_words = words_for(frame_bytes);
        let meta_words = 2 + action_dim.div_ceil(2);
        let slot_words = meta_words + frame_words;
        let stride = (1 + slot_words).next_multiple_of(SLOT_ALIGN_WORDS);
        let total = capacity
            .checked_mul(stride)
            .and_then(|t| t.checked_add(SLOT_ALIGN_WORDS))
            .ok_or_else(|| ReplayError::Config("capacity * observation size overflows".into()))?;
        let data = alloc_words(total);
        // Words to skip so that slot 0 starts on an aligned address (the allocation is only
        // 8-byte aligned).
        let align = SLOT_ALIGN_WORDS * 8;
        let base = (align - data.as_ptr().addr() % align) % align / 8;
        Ok(Self {
            obs_shape: obs_shape.to_vec(),
            dtype,
            action_dim,
            capacity,
            frame_elems,
            frame_bytes,

            meta_words,
            slot_words,
            stride,
            base,
            data,
            counters: CachePadded::new(Counters { cursor: AtomicU64::new(0), live: AtomicI64::new(0) }),
            seed,
            rng: CachePadded::new(Mutex::new(ChaCha8Rng::seed_from_u64(seed))),
        })
    }

    pub fn capacity(&self) -> usize {
        self.capacity
    }
    pub fn obs_shape(&self) -> &[usize] {
        &self.obs_shape
    }
    pub fn dtype(&self) -> ObsDtype {
        self.dtype
    }
    pub fn action_dim(&self) -> usize {
        self.action_dim
    }
    pub fn seed(&self) -> u64 {
        self.seed
    }
    /// Elements of one observation (`prod(obs_shape)`).
    pub fn frame_len(&self) -> usize {
        self.frame_elems
    }
    /// Transitions currently stored. Ghost frames are not counted. At most one per env
    /// stream of the oldest stored transitions may already have lost its `obs` frame to the
    /// writer (it is then skipped by `sample`), so `len()` can exceed the sampleable count
    /// by that much once the ring has wrapped.
    pub fn len(&self) -> usize {
        self.counters.live.load(Ordering::Relaxed).max(0) as usize
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Slots ever reserved (transitions plus ghost frames), wrapping not subtracted.
    pub fn slots_written(&self) -> u64 {
        self.counters.cursor.load(Ordering::Relaxed)
    }
    /// Bytes held by the ring's slot storage.
    pub fn memory_bytes(&self) -> usize {
        self.data.len() * 8
    }

    /// The slot `back` (`< capacity`) absolute indices before the one in slot `pos`: `(a -
    /// back) % capacity` for the `a` that slot `pos` holds, without a division.
    #[inline]
    fn slot_behind(&self, pos: usize, back: usize) -> usize {
        if pos >= back { pos - back } else { pos + self.capacity - back }
    }

    /// The slot of absolute index `p` (a transition's `obs_ptr`), found from slot `pos`, which
    /// holds index `a`: `p % capacity` without a division. None unless `p < a` and `a - p <
    /// capacity` (only then can both still be in the ring). `p` may be garbage (a ghost's
    /// marker, a torn read), so `p < a` is checked on its own: `a - p` wrapped around would
    /// make a small distance of a `p` near `u64::MAX`.
    #[inline]
    fn obs_slot(&self, pos: usize, a: u64, p: u64) -> Option<usize> {
        (p < a && a - p < self.capacity as u64).then(|| self.slot_behind(pos, (a - p) as usize))
    }

    /// The sequence number of slot `pos`.
    #[inline]
    pub(crate) fn seq(&self, pos: usize) -> &AtomicU64 {
        &self.data[self.base + pos * self.stride]
    }

    /// The words of slot `pos` after its sequence number: metadata, then the frame.
    #[inline]
    pub(crate) fn slot(&self, pos: usize) -> &[AtomicU64] {
        let first = self.base + pos * self.stride + 1;
        &self.data[first..first + self.slot_words]
    }

    /// Waits for the writer of absolute index `a - capacity` (only ever waits when a writer
    /// has been lapped: never for readers) and marks the slot as being written. Returns the
    /// slot position and whether the slot held a transition (which is now evicted).
    fn begin_write(&self, a: u64) -> (usize, bool) {
        let c = self.capacity as u64;
        let pos = (a % c) as usize;
        let expected = if a < c { 0 } else { 2 * (a - c + 1) };
        let seq = self.seq(pos);
        while seq.load(Ordering::Acquire) != expected {
            backoff();
        }
        let evicted = expected != 0 && self.slot(pos)[1].load(Ordering::Relaxed) & IS_TRANSITION != 0;
        seq.store(2 * a + 1, Ordering::Relaxed);
        // Orders the odd sequence number before every data store below: a reader that sees
        // any of the new data (and fences) then sees the sequence number change.
        fence(Ordering::Release);
        (pos, evicted)
    }

    /// Writes absolute index `a`; returns whether it evicted a transition.
    fn write_slot(&self, a: u64, meta0: u64, meta1: u64, actions: &[f32], frame: &[u8]) -> bool {
        let (pos, evicted) = self.begin_write(a);
        let s = self.slot(pos);
        s[0].store(meta0, Ordering::Relaxed);
        s[1].store(meta1, Ordering::Relaxed);
        for (k, w) in s[2..self.meta_words].iter().enumerate() {
            let lo = actions.get(2 * k).map_or(0, |x| x.to_bits()) as u64;
            let hi = actions.get(2 * k + 1).map_or(0, |x| x.to_bits()) as u64;
            w.store(lo | (hi << 32), Ordering::Relaxed);
        }
        store_bytes(&s[self.meta_words..], frame);
        self.seq(pos).store(2 * a + 2, Ordering::Release);
        evicted
    }

    /// Whether absolute slot `p` still holds exactly `frame` (seqlock read).
    fn frame_matches(&self, p: u64, frame: &[u8]) -> bool {
        let pos = (p % self.capacity as u64) as usize;
        let seq = self.seq(pos);
        let s1 = seq.load(Ordering::Acquire);
        if s1 != 2 * p + 2 {
            return false;
        }
        let eq = eq_bytes(&self.slot(pos)[self.meta_words..], frame);
        fence(Ordering::Acquire);
        eq && seq.load(Ordering::Relaxed) == s1
    }

    fn check_dtype<T: ObsElement>(&self, what: &'static str) -> Result<()> {
        if T::DTYPE == self.dtype {
            Ok(())
        } else {
            Err(ReplayError::Dtype { what, got: T::DTYPE.name().into(), expected: self.dtype.name().into() })
        }
    }

    /// Inserts one step of `N = batch.rewards.len()` envs. Lock-free: one `fetch_add` reserves
    /// the slots, then each slot is written under its sequence number. `lane` remembers where
    /// each env's `next_obs` went so that the env's next `obs` is not stored again.
    pub fn add_batch<T: ObsElement>(&self, lane: &mut Lane, batch: &Batch<'_, T>) -> Result<Inserted> {
        self.check_dtype::<T>("obs")?;
        let n = batch.rewards.len();
        let fl = self.frame_elems;
        check_len("obs", batch.obs.len(), n, &self.obs_shape, fl)?;
        check_len("next_obs", batch.next_obs.len(), n, &self.obs_shape, fl)?;
        check_len("actions", batch.actions.len(), n, &[self.action_dim], self.action_dim)?;
        check_len("terminated", batch.terminated.len(), n, &[], 1)?;
        check_len("truncated", batch.truncated.len(), n, &[], 1)?;
        if n > self.capacity {
            return Err(ReplayError::BatchTooLarge { n, slots: n, capacity: self.capacity });
        }
        if n == 0 {
            return Ok(Inserted { first_slot: self.counters.cursor.load(Ordering::Relaxed), slots: 0, ghosts: 0 });
        }
        if lane.prev.len() != n {
            lane.prev = vec![None; n];
        }
        let fb = self.frame_bytes;
        let obs: &[u8] = bytemuck::cast_slice(batch.obs);
        let next: &[u8] = bytemuck::cast_slice(batch.next_obs);
        // Link each env's obs to the frame holding its previous next_obs, if it is still
        // there and is byte for byte the same; otherwise it gets a ghost frame of its own.
        let mut link = std::mem::take(&mut lane.link);
        link.clear();
        for e in 0..n {
            let frame = &obs[e * fb..(e + 1) * fb];
            link.push(lane.prev[e].filter(|&p| self.frame_matches(p, frame)));
        }
        let ghosts = link.iter().filter(|l| l.is_none()).count();
        let slots = n + ghosts;
        if slots > self.capacity {
            lane.link = link;
            return Err(ReplayError::BatchTooLarge { n, slots, capacity: self.capacity });
        }
        let first = self.counters.cursor.fetch_add(slots as u64, Ordering::Relaxed);
        let mut a = first;
        let ad = self.action_dim;
        let mut evicted = 0i64;
        for e in 0..n {
            let obs_ptr = match link[e] {
                Some(p) => p,
                None => {
                    evicted += i64::from(self.write_slot(a, NO_OBS, 0, &[], &obs[e * fb..(e + 1) * fb]));
                    a += 1;
                    a - 1
                }
            };
            let (term, trunc) = (batch.terminated[e], batch.truncated[e]);
            let meta1 = batch.rewards[e].to_bits() as u64
                | IS_TRANSITION
                | if term { TERMINATED } else { 0 }
                | if trunc { TRUNCATED } else { 0 };
            let act = &batch.actions[e * ad..(e + 1) * ad];
            evicted += i64::from(self.write_slot(a, obs_ptr, meta1, act, &next[e * fb..(e + 1) * fb]));
            // After an episode end the env's next obs is a reset observation: never a link.
            lane.prev[e] = if term || trunc { None } else { Some(a) };
            a += 1;
        }
        lane.link = link;
        // One update of the shared counter a batch (not two a slot): fewer contended writes.
        self.counters.live.fetch_add(n as i64 - evicted, Ordering::Relaxed);
        Ok(Inserted { first_slot: first, slots, ghosts })
    }

    /// Reads the transition in slot `pos` into row `row` of `out`; false (row garbage) if
    /// the slot holds no complete transition right now. One pass over the data: the copy
    /// goes straight into `out` and is validated afterwards by re-reading the two sequence
    /// numbers (a failed row is simply overwritten by a later draw).
    fn try_read<T: ObsElement>(&self, pos: usize, row: usize, out: &mut SampleOut<'_, T>) -> bool {
        let seq = self.seq(pos);
        let s1 = seq.load(Ordering::Acquire);
        if s1 == 0 || s1 & 1 == 1 {
            return false;
        }
        let a = s1 / 2 - 1;
        let s = self.slot(pos);
        let p = s[0].load(Ordering::Relaxed);
        let meta1 = s[1].load(Ordering::Relaxed);
        if meta1 & IS_TRANSITION == 0 {
            return false;
        }
        let Some(ppos) = self.obs_slot(pos, a, p) else { return false };
        let pseq = self.seq(ppos);
        let sp = pseq.load(Ordering::Acquire);
        if sp != 2 * p + 2 {
            return false;
        }
        let (fl, fb, ad) = (self.frame_elems, self.frame_bytes, self.action_dim);
        {
            let obs: &mut [u8] = bytemuck::cast_slice_mut(&mut out.obs[row * fl..(row + 1) * fl]);
            load_bytes(&self.slot(ppos)[self.meta_words..], &mut obs[..fb]);
            let next: &mut [u8] = bytemuck::cast_slice_mut(&mut out.next_obs[row * fl..(row + 1) * fl]);
            load_bytes(&s[self.meta_words..], &mut next[..fb]);
        }
        let act = &mut out.actions[row * ad..(row + 1) * ad];
        for (k, w) in s[2..self.meta_words].iter().enumerate() {
            let v = w.load(Ordering::Relaxed);
            if let Some(x) = act.get_mut(2 * k) {
                *x = f32::from_bits(v as u32);
            }
            if let Some(x) = act.get_mut(2 * k + 1) {
                *x = f32::from_bits((v >> 32) as u32);
            }
        }
        // Orders every data load above before the re-reads: if any of them saw a newer
        // writer's data, the sequence numbers below have changed.
        fence(Ordering::Acquire);
        if seq.load(Ordering::Relaxed) != s1 || pseq.load(Ordering::Relaxed) != sp {
            return false;
        }
        out.rewards[row] = f32::from_bits(meta1 as u32);
        out.terminated[row] = meta1 & TERMINATED != 0;
        out.truncated[row] = meta1 & TRUNCATED != 0;
        out.indices[row] = pos as i64;
        true
    }

    /// Prefetches slot `pos`: its first line (sequence number and metadata) or, `whole`,
    /// every line of it.
    #[cfg(not(loom))]
    #[inline(always)]
    fn prefetch_slot(&self, pos: usize, whole: bool) {
        let first = self.base + pos * self.stride;
        let words = if whole && self.stride <= PREFETCH_ALL_MAX_WORDS { 1 + self.slot_words } else { 1 };
        if let Some(slot) = self.data.get(first..first + words) {
            prefetch_lines(slot);
        }
    }

    /// Prefetches what `try_read` of slot `pos` will copy: its frame and, through its
    /// `obs_ptr` (relaxed loads of the line prefetched earlier), the `obs` frame. Nothing is
    /// validated: a garbage pointer (a ghost's marker, a torn read) only wastes a hint.
    #[cfg(not(loom))]
    #[inline(always)]
    fn prefetch_frames(&self, pos: usize) {
        self.prefetch_slot(pos, true);
        let a = (self.seq(pos).load(Ordering::Relaxed) / 2).wrapping_sub(1);
        if let Some(ppos) = self.obs_slot(pos, a, self.slot(pos)[0].load(Ordering::Relaxed)) {
            self.prefetch_slot(ppos, true);
        }
    }

    /// One attempt at every row of `out`: row `r` gets the transition in slot
    /// `out.indices[r]` (a position drawn by the caller), or `out.indices[r] = -1` if that
    /// slot holds no complete transition. Software-pipelined: while row `r` is copied, the
    /// frames of row `r + AHEAD` and the slot line of row `r + 2 AHEAD` are on their way, so
    /// a row's ~20 cache misses (small frames) overlap with the copies of the rows before it
    /// instead of stalling them. Large batches are split in two halves gathered on two
    /// threads (rayon), recursively: a single core's copy loop is slower than the memory
    /// system (atomic word copies do not vectorise), two cores are not.
    fn gather<T: ObsElement>(&self, out: &mut SampleOut<'_, T>) {
        let rows = out.rewards.len();
        #[cfg(not(loom))]
        {
            if rows >= 2 && rows * 2 * self.frame_bytes >= PARALLEL_MIN_BYTES {
                let (mut lo, mut hi) = out.split_at(rows / 2, self.frame_elems, self.action_dim);
                rayon::join(|| self.gather(&mut lo), || self.gather(&mut hi));
                return;
            }
            for &pos in out.indices.iter().take(2 * AHEAD) {
                self.prefetch_slot(pos as usize, false);
            }
            for &pos in out.indices.iter().take(AHEAD) {
                self.prefetch_frames(pos as usize);
            }
        }
        for row in 0..rows {
            #[cfg(not(loom))]
            {
                if let Some(&pos) = out.indices.get(row + 2 * AHEAD) {
                    self.prefetch_slot(pos as usize, false);
                }
                if let Some(&pos) = out.indices.get(row + AHEAD) {
                    self.prefetch_frames(pos as usize);
                }
            }
            let pos = out.indices[row] as usize;
            if !self.try_read(pos, row, out) {
                out.indices[row] = -1;
            }
        }
    }

    fn check_out<T: ObsElement>(&self, out: &SampleOut<'_, T>) -> Result<usize> {
        self.check_dtype::<T>("obs output")?;
        let b = out.rewards.len();
        let fl = self.frame_elems;
        check_len("obs output", out.obs.len(), b, &self.obs_shape, fl)?;
        check_len("next_obs output", out.next_obs.len(), b, &self.obs_shape, fl)?;
        check_len("actions output", out.actions.len(), b, &[self.action_dim], self.action_dim)?;
        check_len("terminated output", out.terminated.len(), b, &[], 1)?;
        check_len("truncated output", out.truncated.len(), b, &[], 1)?;
        check_len("indices output", out.indices.len(), b, &[], 1)?;
        Ok(b)
    }

    /// Draws `out.rewards.len()` transitions uniformly (with replacement) among the complete
    /// ones and gathers them into `out`, using the caller's `rng`; never blocks a writer.
    ///
    /// Draws are slot positions, uniform over the slots written so far (`min(written,
    /// capacity)`); a draw landing on a ghost frame, on a slot being overwritten or on a
    /// transition whose `obs` frame was overwritten is rejected and redrawn, which keeps each
    /// row a uniform draw over the complete transitions.
    pub fn sample_with<T: ObsElement, R: Rng + ?Sized>(&self, rng: &mut R, out: &mut SampleOut<'_, T>) -> Result<()> {
        self.sample_impl(out, |hi, idx| {
            for i in idx {
                *i = rng.random_range(0..hi) as i64;
            }
        })
    }

    /// [`Self::sample_with`] with the ring's own seeded ChaCha8 generator. Deterministic given
    /// the seed and the sequence of inserts when nothing is inserted concurrently. The
    /// generator's lock is held only while indices are drawn, never while copying, and
    /// writers never take it.
    pub fn sample_into<T: ObsElement>(&self, out: &mut SampleOut<'_, T>) -> Result<()> {
        self.sample_impl(out, |hi, idx| {
            let mut rng = self.rng.lock().unwrap_or_else(|e| e.into_inner());
            for i in idx {
                *i = rng.random_range(0..hi) as i64;
            }
        })
    }

    /// Slots to draw from: `min(cursor, capacity)`, or `Empty`.
    fn draw_range(&self) -> Result<u64> {
        let hi = self.counters.cursor.load(Ordering::Relaxed).min(self.capacity as u64);
        // `len()` can disagree with a relaxed read of the cursor (found by loom).
        if hi == 0 || self.is_empty() { Err(ReplayError::Empty) } else { Ok(hi) }
    }

    /// All `B` positions are drawn first (into `out.indices`, so nothing is allocated), then
    /// gathered in one (parallel) pass; rows whose draw was rejected are then redrawn one by
    /// one, in row order. The draws of a row stop at its first accepted one, so every row is
    /// uniform over the complete transitions, and the sequence of draws depends only on the
    /// generator and the ring's contents (deterministic).
    fn sample_impl<T: ObsElement>(&self, out: &mut SampleOut<'_, T>, mut draw: impl FnMut(u64, &mut [i64])) -> Result<()> {
        let b = self.check_out(out)?;
        if b == 0 {
            return Ok(());
        }
        // Give up after this many draws (loom: a few, to keep the model small).
        let max_draws = if cfg!(loom) { 4 * b } else { b.saturating_mul(64).saturating_add(4096) };
        draw(self.draw_range()?, out.indices);
        let mut drawn = b;
        self.gather(out);
        for row in 0..b {
            while out.indices[row] < 0 {
                if drawn >= max_draws {
                    return Err(ReplayError::Starved(b));
                }
                draw(self.draw_range()?, &mut out.indices[row..row + 1]);
                drawn += 1;
                let pos = out.indices[row] as usize;
                if !self.try_read(pos, row, out) {
                    out.indices[row] = -1;
                }
            }
        }
        Ok(())
    }

    // ---- used by persistence ----

    /// Words of a slot after its sequence number (what `save` writes after it).
    pub(crate) fn slot_words(&self) -> usize {
        self.slot_words
    }
    pub(crate) fn counters(&self) -> (&AtomicU64, &AtomicI64) {
        (&self.counters.cursor, &self.counters.live)
    }
    pub(crate) fn rng_state(&self) -> ([u8; 32], u64, u128) {
        let rng = self.rng.lock().unwrap_or_else(|e| e.into_inner());
        (rng.get_seed(), rng.get_stream(), rng.get_word_pos())
    }
    pub(crate) fn set_rng_state(&self, seed: [u8; 32], stream: u64, word_pos: u128) {
        let mut rng = ChaCha8Rng::from_seed(seed);
        rng.set_stream(stream);
        rng.set_word_pos(word_pos);
        *self.rng.lock().unwrap_or_else(|e| e.into_inner()) = rng;
    }
}

#[cfg(all(test, not(loom)))]
mod tests {
    use super::*;

    #[test]
    fn slots_start_on_cache_lines_and_do_not_overlap() {
        for (shape, dtype) in [(&[128usize][..], ObsDtype::F32), (&[3, 64, 64][..], ObsDtype::U8), (&[5][..], ObsDtype::U8)] {
            let ring = ReplayRing::new(7, shape, dtype, 3, 0).unwrap();
            for pos in 0..7 {
                let seq = std::ptr::from_ref(ring.seq(pos)).addr();
                assert_eq!(seq % (SLOT_ALIGN_WORDS * 8), 0, "slot {pos} of {shape:?}");
                let slot = ring.slot(pos);
                assert_eq!(slot.len(), ring.meta_words + words_for(ring.frame_bytes));
                let end = slot.as_ptr_range().end.addr();
                assert!(end <= seq + ring.stride * 8, "slot {pos} runs into the next one");
            }
            assert!(ring.memory_bytes() >= 7 * ring.stride * 8);
        }
    }

    #[test]
    fn obs_slot_accepts_only_indices_behind_within_a_lap() {
        let ring = ReplayRing::new(9, &[4], ObsDtype::U8, 3, 0).unwrap();
        // Slot 2 holds absolute index 20 (20 % 9 == 2).
        assert_eq!(ring.obs_slot(2, 20, 19), Some(1));
        assert_eq!(ring.obs_slot(2, 20, 12), Some(3)); // 12 % 9, a lap minus one behind
        assert_eq!(ring.obs_slot(2, 20, 11), None); // a whole lap behind: overwritten
        assert_eq!(ring.obs_slot(2, 20, 20), None);
        assert_eq!(ring.obs_slot(2, 20, 21), None);
        // Garbage near u64::MAX (a ghost's NO_OBS marker) in a slot of the first lap: `a - p`
        // wrapped around would be a distance of a few slots.
        assert_eq!(ring.obs_slot(2, 2, 1), Some(1));
        assert_eq!(ring.obs_slot(2, 2, NO_OBS), None);
        assert_eq!(ring.obs_slot(2, 2, u64::MAX - 3), None);
        assert_eq!(ring.obs_slot(2, 20, NO_OBS), None);
    }
}
