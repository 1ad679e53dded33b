//! Criterion benchmarks of the replay ring: insert (N = 8 envs a batch) and sample(256), for
//! 3x64x64 uint8 images and 128-float features, plus a plain copy of the same bytes and
//! insertion from 2 threads vs 1. `cargo bench --bench replay`.
use std::hint::black_box;
use std::time::Instant;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use dirl_replay::{Batch, Lane, ObsDtype, ObsElement, ReplayRing, SampleOut};

const N: usize = 8;
const B: usize = 256;

fn rnd(seed: u64, n: usize) -> Vec<u8> {
    let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    (0..n)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x as u8
        })
        .collect()
}

fn frames<T: ObsElement>(seed: u64, elems: usize) -> Vec<T> {
    let bytes = rnd(seed, elems * size_of::<T>());
    let mut v = vec![T::zeroed(); elems];
    dirl_replay::bytemuck::cast_slice_mut::<T, u8>(&mut v).copy_from_slice(&bytes);
    if T::DTYPE == ObsDtype::F32 {
        for x in dirl_replay::bytemuck::cast_slice_mut::<T, f32>(&mut v) {
            *x = (*x).clamp(-1e30, 1e30); // no NaNs, not that it matters
        }
    }
    v
}

fn insert_all<T: ObsElement>(ring: &ReplayRing, lane: &mut Lane, steps: usize, seed: u64) {
    let fl = ring.frame_len();
    let mut cur = frames::<T>(seed, N * fl);
    let (a, r, f) = (vec![0.5f32; N * 3], vec![1.0f32; N], vec![false; N]);
    for s in 0..steps {
        let next = frames::<T>(seed + 1 + s as u64, N * fl);
        ring.add_batch(lane, &Batch { obs: &cur, actions: &a, rewards: &r, terminated: &f, truncated: &f, next_obs: &next })
            .unwrap();
        cur = next;
    }
}

fn bench_kind<T: ObsElement + Send + Sync>(c: &mut Criterion, name: &str, shape: &[usize], capacity: usize) {
    let ring = ReplayRing::new(capacity, shape, T::DTYPE, 3, 0).unwrap();
    let fl = ring.frame_len();
    let mut lane = Lane::new();
    insert_all::<T>(&ring, &mut lane, capacity / N, 1);
    let mut g = c.benchmark_group(format!("replay/{name}"));
    g.sample_size(20);

    let obs = frames::<T>(7, N * fl);
    let (a, r, f) = (vec![0.5f32; N * 3], vec![1.0f32; N], vec![false; N]);
    let batch = Batch { obs: &obs, actions: &a, rewards: &r, terminated: &f, truncated: &f, next_obs: &obs };
    g.throughput(Throughput::Elements(N as u64));
    g.bench_function("insert N=8", |bch| bch.iter(|| ring.add_batch(&mut lane, black_box(&batch)).unwrap()));

    let (mut o, mut no) = (vec![T::zeroed(); B * fl], vec![T::zeroed(); B * fl]);
    let (mut ac, mut rw, mut te, mut tr, mut ix) = (vec![0f32; B * 3], vec![0f32; B], vec![false; B], vec![false; B], vec![0i64; B]);
    let bytes = 2 * B * fl * size_of::<T>();
    g.throughput(Throughput::Bytes(bytes as u64));
    g.bench_function("sample 256", |bch| {
        bch.iter(|| {
            ring.sample_into(&mut SampleOut {
                obs: &mut o,
                actions: &mut ac,
                rewards: &mut rw,
                next_obs: &mut no,
                terminated: &mut te,
                truncated: &mut tr,
                indices: &mut ix,
            })
            .unwrap()
        })
    });
    // A plain copy of the same number of bytes, from a source bigger than the caches.
    let src = rnd(3, (256 << 20) / bytes * bytes);
    let mut dst = vec![0u8; bytes];
    let mut k = 0;
    g.bench_function("plain copy of the same bytes", |bch| {
        bch.iter(|| {
            let off = (k % (src.len() / bytes)) * bytes;
            dst.copy_from_slice(&src[off..off + bytes]);
            k += 1;
            black_box(&dst);
        })
    });
    // Insertion from 2 threads vs 1, same total number of batches.
    g.throughput(Throughput::Elements((2000 * N) as u64));
    for threads in [1usize, 2] {
        g.bench_function(format!("insert 2000 batches from {threads} thread(s)"), |bch| {
            bch.iter_custom(|iters| {
                let mut total = std::time::Duration::ZERO;
                for _ in 0..iters {
                    let t0 = Instant::now();
                    std::thread::scope(|s| {
                        for t in 0..threads {
                            let ring = &ring;
                            let obs = frames::<T>(100 + t as u64, N * fl);
                            s.spawn(move || {
                                let mut lane = Lane::new();
                                let (a, r, f) = (vec![0.5f32; N * 3], vec![1.0f32; N], vec![false; N]);
                                let b = Batch { obs: &obs, actions: &a, rewards: &r, terminated: &f, truncated: &f, next_obs: &obs };
                                for _ in 0..2000 / threads {
                                    ring.add_batch(&mut lane, &b).unwrap();
                                }
                            });
                        }
                    });
                    total += t0.elapsed();
                }
                total
            })
        });
    }
    g.finish();
}

fn benches(c: &mut Criterion) {
    bench_kind::<u8>(c, "image_3x64x64_u8", &[3, 64, 64], 50_000);
    bench_kind::<f32>(c, "features_128_f32", &[128], 100_000);
}

criterion_group!(replay, benches);
criterion_main!(replay);
