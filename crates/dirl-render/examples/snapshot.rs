//! Renders driver's-eye views along a track and writes them as one PNG grid.
//!
//! ```text
//! cargo run --release -p dirl-render --example snapshot -- [TRACK] [SIZE] [VIEWS] [OUT.png] [SEED]
//! ```
//! Defaults: `dirl-technical 64 16 snapshot.png` (no appearance seed). The cameras stand on
//! the centre line, 1.1 m above the road, evenly spaced along the track.

use std::fs::File;
use std::io::BufWriter;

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
    let track_name = args.first().map(String::as_str).unwrap_or("dirl-technical");
    let size: u32 = args.get(1).map(|s| s.parse()).transpose()?.unwrap_or(64);
    let views: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(16);
    let out_path = args.get(3).map(String::as_str).unwrap_or("snapshot.png");
    let seed: Option<u64> = args.get(4).map(|s| s.parse()).transpose()?;

    let track = Track::load(track_name)?;
    let cfg = RenderConfig { width: size, height: size, appearance_seed: seed, ..Default::default() };
    let mut renderer = BatchRenderer::new(&track, views, cfg)?;
    let cameras: Vec<Camera> =
        (0..views).map(|i| Camera::on_track(&track, track.length() * i as f64 / views as f64, 0.0, 1.1)).collect();
    let mut images = vec![0u8; views * renderer.image_bytes()];
    renderer.render(&cameras, &mut images)?;

    // Grid of views, 1 px gaps.
    let cols = (views as f64).sqrt().ceil() as usize;
    let rows = views.div_ceil(cols);
    let s = size as usize;
    let (gw, gh) = (cols * (s + 1) - 1, rows * (s + 1) - 1);
    let mut grid = vec![0u8; gw * gh * 3];
    let plane = s * s;
    for (i, img) in images.chunks_exact(3 * plane).enumerate() {
        let (cx, cy) = ((i % cols) * (s + 1), (i / cols) * (s + 1));
        for y in 0..s {
            for x in 0..s {
                for c in 0..3 {
                    grid[((cy + y) * gw + cx + x) * 3 + c] = img[c * plane + y * s + x];
                }
            }
        }
    }
    let mut enc = png::Encoder::new(BufWriter::new(File::create(out_path)?), gw as u32, gh as u32);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.write_header()?.write_image_data(&grid)?;
    println!(
        "{}: {views} views of {size}x{size} on {} ({} triangles in the scene, {} drawn) -> {out_path}",
        renderer.adapter_info(),
        track.name,
        renderer.scene_triangles(),
        renderer.last_triangles()
    );
    Ok(())
}
