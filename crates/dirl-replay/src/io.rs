//! `save` / `load`: one binary file, little-endian (format in the crate docs).

use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::Path;

use crate::error::{ReplayError, Result};
use crate::ring::{ObsDtype, ReplayRing};
use crate::sync::{Ordering, backoff, fence};

const MAGIC: &[u8; 8] = b"DIRLRING";
/// Version 2: a slot never written (sequence number 0) is stored as its sequence number alone,
/// so a ring saved early in training is as big as what it holds, not as its capacity.
const VERSION: u32 = 2;

fn rd_u64(r: &mut impl Read) -> Result<u64> {
    let mut b = [0u8; 8];
    r.read_exact(&mut b)?;
    Ok(u64::from_le_bytes(b))
}

fn rd_usize(r: &mut impl Read, what: &str) -> Result<usize> {
    let v = rd_u64(r)?;
    usize::try_from(v).map_err(|_| ReplayError::Format(format!("saved ring: {what} {v} does not fit in memory")))
}

impl ReplayRing {
    /// Writes the ring (every written slot, the cursor, the sampling generator's state) to `path`.
    /// Each slot is copied under its sequence number, so concurrent inserts cannot produce a
    /// torn slot, but the file is only a consistent snapshot if nothing is inserted while it
    /// is written. Lanes are not saved: after `load`, each env's first `obs` is stored again.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        let mut w = BufWriter::with_capacity(1 << 20, File::create(path)?);
        w.write_all(MAGIC)?;
        w.write_all(&VERSION.to_le_bytes())?;
        w.write_all(&[self.dtype().code()])?;
        for v in [self.capacity() as u64, self.action_dim() as u64, self.seed(), self.obs_shape().len() as u64] {
            w.write_all(&v.to_le_bytes())?;
        }
        for &d in self.obs_shape() {
            w.write_all(&(d as u64).to_le_bytes())?;
        }
        let (seed, stream, word_pos) = self.rng_state();
        w.write_all(&seed)?;
        w.write_all(&stream.to_le_bytes())?;
        w.write_all(&word_pos.to_le_bytes())?;
        let stride = self.slot_words();
        let (cursor, _) = self.counters();
        w.write_all(&cursor.load(Ordering::Acquire).to_le_bytes())?;
        w.write_all(&(self.len() as u64).to_le_bytes())?;
        let mut buf = vec![0u8; (stride + 1) * 8];
        for pos in 0..self.capacity() {
            let (seq, words) = (self.seq(pos), self.slot(pos));
            let written = loop {
                let s1 = seq.load(Ordering::Acquire);
                if s1 & 1 == 1 {
                    backoff();
                    continue;
                }
                buf[..8].copy_from_slice(&s1.to_le_bytes());
                if s1 == 0 {
                    break 8; // never written: nothing to copy (a writer now would make it odd first)
                }
                for (k, x) in words.iter().enumerate() {
                    buf[8 + 8 * k..16 + 8 * k].copy_from_slice(&x.load(Ordering::Relaxed).to_le_bytes());
                }
                fence(Ordering::Acquire);
                if seq.load(Ordering::Relaxed) == s1 {
                    break buf.len();
                }
            };
            w.write_all(&buf[..written])?;
        }
        w.flush()?;
        Ok(())
    }

    /// Reads a ring written by [`ReplayRing::save`].
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let mut r = BufReader::with_capacity(1 << 20, File::open(path)?);
        let bad = |m: &str| ReplayError::Format(format!("{}: {m}", path.display()));
        let mut magic = [0u8; 8];
        r.read_exact(&mut magic).map_err(|_| bad("not a saved replay ring (too short)"))?;
        if &magic != MAGIC {
            return Err(bad("not a saved replay ring (bad magic)"));
        }
        let mut v = [0u8; 4];
        r.read_exact(&mut v)?;
        let version = u32::from_le_bytes(v);
        if version != VERSION && version != 1 {
            return Err(bad(&format!("saved with format version {version}, this build reads 1 and {VERSION}")));
        }
        let mut code = [0u8; 1];
        r.read_exact(&mut code)?;
        let dtype = ObsDtype::from_code(code[0]).ok_or_else(|| bad("unknown observation dtype"))?;
        let capacity = rd_usize(&mut r, "capacity")?;
        let action_dim = rd_usize(&mut r, "action_dim")?;
        let seed = rd_u64(&mut r)?;
        let ndim = rd_usize(&mut r, "ndim")?;
        if ndim > 16 {
            return Err(bad("implausible number of observation dimensions"));
        }
        let shape = (0..ndim).map(|_| rd_usize(&mut r, "obs dimension")).collect::<Result<Vec<_>>>()?;
        let mut rseed = [0u8; 32];
        r.read_exact(&mut rseed)?;
        let stream = rd_u64(&mut r)?;
        let mut wp = [0u8; 16];
        r.read_exact(&mut wp)?;
        let word_pos = u128::from_le_bytes(wp);
        let cursor = rd_u64(&mut r)?;
        let live = rd_u64(&mut r)?;
        let ring = ReplayRing::new(capacity, &shape, dtype, action_dim, seed)?;
        ring.set_rng_state(rseed, stream, word_pos);
        let stride = ring.slot_words();
        let (cur, liv) = ring.counters();
        let live = i64::try_from(live).map_err(|_| bad("corrupt transition count"))?;
        let mut buf = vec![0u8; (stride + 1) * 8];
        let mut b8 = [0u8; 8];
        for pos in 0..capacity {
            let seq = ring.seq(pos);
            r.read_exact(&mut buf[..8]).map_err(|_| bad("truncated file"))?;
            b8.copy_from_slice(&buf[..8]);
            let s = u64::from_le_bytes(b8);
            if s & 1 == 1 || s > 2 * cursor {
                return Err(bad("corrupt slot sequence number"));
            }
            if s == 0 && version >= 2 {
                continue; // never written: the new ring's slot is already empty
            }
            r.read_exact(&mut buf[8..]).map_err(|_| bad("truncated file"))?;
            seq.store(s, Ordering::Relaxed);
            for (k, x) in ring.slot(pos).iter().enumerate() {
                b8.copy_from_slice(&buf[8 + 8 * k..16 + 8 * k]);
                x.store(u64::from_le_bytes(b8), Ordering::Relaxed);
            }
        }
        cur.store(cursor, Ordering::Release);
        liv.store(live, Ordering::Release);
        Ok(ring)
    }
}
