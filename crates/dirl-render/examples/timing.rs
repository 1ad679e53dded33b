//! Median time of one `render` call for a batch of views spread along a track.
//!
//! ```text
//! cargo run --release -p dirl-render --example timing -- [TRACK] [VIEWS] [SIZE] [REPEATS]
//! ```

use std::time::Instant;

use dirl_render::{BatchRenderer, Camera, RenderConfig};
use dirl_sim::Track;

fn main() {
    if let Err(e) = run() {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}

fn run() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let track = Track::load(args.first().map(String::as_str).unwrap_or("dirl-speedway"))?;
    let n: usize = args.get(1).map(|s| s.parse()).transpose()?.unwrap_or(256);
    let size: u32 = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(64);
    let repeats: usize = args.get(3).map(|s| s.parse()).transpose()?.unwrap_or(30);
    let cfg = RenderConfig { width: size, height: size, ..Default::default() };
    let mut r = BatchRenderer::new(&track, n, cfg)?;
    let cams: Vec<Camera> = (0..n)
        .map(|i| {
            let lateral = ((i * 7) % 11) as f64 / 10.0 * 8.0 - 4.0;
            Camera::on_track(&track, track.length() * (i as f64 + 0.37) / n as f64, lateral, 1.1)
        })
        .collect();
    let mut out = vec![0u8; n * r.image_bytes()];
    r.render(&cams, &mut out)?;
    let cpu0 = cpu_seconds();
    let mut times: Vec<f64> = (0..repeats)
        .map(|_| {
            let t = Instant::now();
            r.render(&cams, &mut out).unwrap();
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    let cpu = (cpu_seconds() - cpu0) / repeats as f64 * 1e3;
    times.sort_by(f64::total_cmp);
    println!(
        "{} | {} on {}: {n} views {size}x{size}: min {:.2} median {:.2} ms ({:.0} views/s), CPU {cpu:.1} ms a batch (all threads), {:.0} triangles a view",
        r.adapter_info(),
        env!("CARGO_PKG_NAME"),
        track.name,
        times[0],
        times[times.len() / 2],
        n as f64 / times[times.len() / 2] * 1e3,
        r.last_triangles() as f64 / n as f64
    );
    Ok(())
}

/// CPU time of this process so far, all threads (s); 0 where /proc is missing.
fn cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else { return 0.0 };
    let Some(rest) = stat.rsplit(')').next() else { return 0.0 };
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11).and_then(|s| s.parse().ok()).unwrap_or(0.0) + f.get(12).and_then(|s| s.parse::<f64>().ok()).unwrap_or(0.0);
    ticks / 100.0
}
