//! Batched first-person rendering: N = 1, 16, 64, 256 views of 64x64 in one `render` call
//! (one submission, one readback), cameras spread along the default track and across the
//! road the way a batch of cars would be. Prints the adapter and the triangles drawn a view.
//! Run: `cargo bench --bench render`. Without a graphics adapter it prints why and skips.

use std::time::Duration;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use dirl_render::{BatchRenderer, Camera, RenderConfig};
use dirl_sim::track::{DEFAULT_TRACK, Track};

fn cameras(track: &Track, n: usize) -> Vec<Camera> {
    (0..n)
        .map(|i| {
            let s = track.length() * (i as f64 + 0.37) / n as f64;
            let lateral = ((i * 7) % 11) as f64 / 10.0 * 8.0 - 4.0;
            Camera::on_track(track, s, lateral, 1.1)
        })
        .collect()
}

fn bench_render(c: &mut Criterion) {
    let track = Track::load(DEFAULT_TRACK).unwrap();
    let mut group = c.benchmark_group("render_64x64");
    group.sample_size(20).measurement_time(Duration::from_secs(8));
    for &n in &[1usize, 16, 64, 256] {
        let mut renderer = match BatchRenderer::new(&track, n, RenderConfig::default()) {
            Ok(r) => r,
            Err(e) => {
                eprintln!("SKIP: render bench: {e}");
                return;
            }
        };
        let cams = cameras(&track, n);
        let mut out = vec![0u8; n * renderer.image_bytes()];
        renderer.render(&cams, &mut out).unwrap();
        eprintln!(
            "render n={n}: {} | {:.0} triangles a view (scene {})",
            renderer.adapter_info(),
            renderer.last_triangles() as f64 / n as f64,
            renderer.scene_triangles()
        );
        group.throughput(Throughput::Elements(n as u64));
        group.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| renderer.render(&cams, &mut out).unwrap());
        });
    }
    group.finish();
}

criterion_group!(benches, bench_render);
criterion_main!(benches);
