//! Glue between a `dirl_sim` batch and the renderer: the driver's-eye cameras of every car,
//! and the speed bar drawn into each image.
//!
//! The speed bar (a heads-up display, like the indicator bar of gymnasium's CarRacing) puts
//! the one thing a single frame cannot show, the car's speed, into the pixels: the bottom
//! `SPEED_BAR_ROWS` rows of each image are black with a white bar from the left whose length is
//! `width * min(1, speedX / SPEED_BAR_FULL_KMH)` pixels (rounded). A policy "from images only"
//! can then regulate its speed, as the paper's TORCS screenshots allowed.

use dirl_sim::vec_env::VecEnv;

use crate::Camera;

/// Rows at the bottom of each image used by the speed bar.
pub const SPEED_BAR_ROWS: u32 = 4;
/// Speed (km/h) at which the bar fills the width.
pub const SPEED_BAR_FULL_KMH: f32 = 300.0;

/// The driver's-eye camera of every car of `envs`, into `out` (resized to the batch).
pub fn cameras_of(envs: &VecEnv, out: &mut Vec<Camera>) {
    out.clear();
    out.extend(envs.envs().iter().map(|env| {
        let (eye, rot) = env.camera_pose();
        Camera { position: eye.to_array(), rotation: rot.to_array() }
    }));
}

/// Draws the speed bar of each image (`speeds_kmh[i]` for view i) into channel-first RGB
/// images of `width` x `height`.
pub fn draw_speed_bars(images: &mut [u8], width: u32, height: u32, speeds_kmh: &[f32]) {
    let (w, h) = (width as usize, height as usize);
    let rows = (SPEED_BAR_ROWS as usize).min(h);
    let plane = w * h;
    for (img, &v) in images.chunks_exact_mut(3 * plane).zip(speeds_kmh) {
        let frac = if v.is_finite() { (v / SPEED_BAR_FULL_KMH).clamp(0.0, 1.0) } else { 0.0 };
        let lit = (frac * w as f32).round() as usize;
        for c in 0..3 {
            for y in h - rows..h {
                let row = &mut img[c * plane + y * w..c * plane + (y + 1) * w];
                row[..lit].fill(255);
                row[lit..].fill(0);
            }
        }
    }
}

/// Renders the driver's view of every car of `envs`, each on its own track (the renderer must
/// have been made for the batch's tracks, in the same order: `BatchRenderer::with_tracks`),
/// into `out` (N x 3 x H x W, resized), with the speed bar when `speed_bar`. `cameras` is scratch space kept between calls.
pub fn render_batch(
    envs: &VecEnv,
    renderer: &mut crate::BatchRenderer,
    cameras: &mut Vec<Camera>,
    speed_bar: bool,
    out: &mut Vec<u8>,
) -> Result<(), crate::RenderError> {
    cameras_of(envs, cameras);
    out.resize(cameras.len() * renderer.image_bytes(), 0);
    renderer.render_on(cameras, envs.track_of(), out)?;
    if speed_bar {
        let speeds: Vec<f32> = envs.envs().iter().map(|e| e.sensors().speed_x as f32).collect();
        draw_speed_bars(out, renderer.width(), renderer.height(), &speeds);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn speed_bar_length_follows_speed() {
        let (w, h) = (64u32, 8u32);
        let mut img = vec![7u8; 2 * 3 * 64 * 8];
        draw_speed_bars(&mut img, w, h, &[150.0, 400.0]);
        let plane = 64 * 8;
        let last_row = |i: usize, c: usize| &img[i * 3 * plane + c * plane + 7 * 64..i * 3 * plane + c * plane + 8 * 64];
        assert_eq!(last_row(0, 0).iter().filter(|&&p| p == 255).count(), 32);
        assert!(last_row(1, 2).iter().all(|&p| p == 255));
        // Rows above the bar are untouched.
        assert_eq!(img[3 * 64], 7);
    }
}
