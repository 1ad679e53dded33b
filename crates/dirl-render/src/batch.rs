//! Glue between a `dirl_sim` batch and the renderer: the driver's-eye cameras of every car,
//! and the speed bar drawn into each image.
//!
//! The speed bar (a heads-up display, like the indicator bar of gymnasium's CarRacing) puts
//! the one thing a single frame cannot show, the car's speed, into the pixels: the bottom
//! `SPEED_BAR_ROWS` rows of each image are black with a white bar from the left whose length is
//! `width * min(1, speedX / SPEED_BAR_FULL_KMH)` pixels (rounded). A policy "from images only"
//! can then regulate its speed, as the paper's TORCS screenshots allowed.
//!
//! [`ViewLook`] is the optional per-car visual randomisation (colours, sky, light, camera
//! height and pitch), drawn from (seed, car, episode).

use dirl_sim::vec_env::VecEnv;
use glam::{Quat, Vec3};

use crate::Camera;
use crate::scene::{SURFACE_CLASSES, SplitMix, SurfaceClass};

/// Largest eye-height offset of the camera jitter at strength 1 (m).
pub const MAX_EYE_JITTER: f32 = 0.10;
/// Largest pitch offset of the camera jitter at strength 1 (degrees).
pub const MAX_PITCH_JITTER_DEG: f32 = 1.5;

/// One car's look under visual randomisation, held for an episode: multipliers of the
/// scene's colours (one a [`SurfaceClass`], with the overall brightness in them), of the sky
/// and of the background ground, a turn of the light, and the camera's jitter. Everything
/// is relative to the renderer's [`crate::scene::Appearance`] under the view's track's
/// `Graphic` section, so it works on the fixed look, on an `appearance_seed` look and on any
/// track file's light and sky alike.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewLook {
    /// RGB multipliers of the baked colours, indexed by `SurfaceClass as usize` (each in
    /// [0, 2]).
    pub tint: [[f32; 3]; SURFACE_CLASSES],
    /// RGB multipliers of the sky's top and horizon colours and of the ground beyond the mesh.
    pub sky_top: [f32; 3],
    pub sky_horizon: [f32; 3],
    pub ground: [f32; 3],
    /// Turn of the light's direction about the vertical (rad) and change of its elevation (rad).
    pub light_azimuth: f32,
    pub light_elevation: f32,
    /// Added to the appearance's ambient term.
    pub ambient: f32,
    /// Eye height offset (m) and pitch offset (rad, nose up positive).
    pub eye_dz: f32,
    pub pitch: f32,
}

impl ViewLook {
    /// No change: the renderer's look as it is.
    pub const IDENTITY: ViewLook = ViewLook {
        tint: [[1.0; 3]; SURFACE_CLASSES],
        sky_top: [1.0; 3],
        sky_horizon: [1.0; 3],
        ground: [1.0; 3],
        light_azimuth: 0.0,
        light_elevation: 0.0,
        ambient: 0.0,
        eye_dz: 0.0,
        pitch: 0.0,
    };

    /// The look of car `car` in its episode `episode` of a batch seeded `seed`, at `strength`
    /// in (0, 1] (it scales every range; 1: brightness x/÷ 1.35, surface colours up to about
    /// ±30 %, the light turned by up to 180° about the vertical, eye ±10 cm, pitch ±1.5°).
    /// Deterministic: the same arguments give the same look.
    pub fn draw(seed: u64, car: u64, episode: u64, strength: f32) -> ViewLook {
        let mut h = SplitMix(seed ^ 0x5EED_0F10_0C0F_FEE5);
        let a = h.next_u64() ^ car.wrapping_mul(0x9E37_79B9_7F4A_7C15);
        let b = SplitMix(a).next_u64() ^ episode.wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
        let mut rng = SplitMix(SplitMix(b).next_u64());
        let s = strength.clamp(0.0, 1.0);
        let mut sym = |r: f32| s * r * (2.0 * rng.unit() - 1.0);
        let brightness = sym(0.3).exp();
        // (scale of the whole class, of each channel): the road stays grey, lines and kerbs stay
        // near white and red, run-off, barriers and objects change the most.
        let ranges: [(f32, f32); SURFACE_CLASSES] =
            [(0.25, 0.05), (0.1, 0.04), (0.15, 0.12), (0.25, 0.2), (0.2, 0.12), (0.3, 0.25), (0.3, 0.25)];
        let mut tint = [[1.0; 3]; SURFACE_CLASSES];
        for (t, &(whole, channel)) in tint.iter_mut().zip(&ranges) {
            let k = brightness * sym(whole).exp();
            for c in t.iter_mut() {
                *c = (k * sym(channel).exp()).clamp(0.0, 2.0);
            }
        }
        let mut mul = |r: f32| [sym(r).exp(), sym(r).exp(), sym(r).exp()];
        let sky_top = mul(0.25);
        let sky_horizon = mul(0.08);
        let ground = tint[SurfaceClass::Side as usize];
        ViewLook {
            tint,
            sky_top,
            sky_horizon,
            ground,
            light_azimuth: sym(std::f32::consts::PI),
            light_elevation: sym(0.35),
            ambient: sym(0.1),
            eye_dz: sym(MAX_EYE_JITTER),
            pitch: sym(MAX_PITCH_JITTER_DEG.to_radians()),
        }
    }

    /// `camera` with this look's eye height and pitch offsets.
    pub fn jitter(&self, camera: Camera) -> Camera {
        if self.eye_dz == 0.0 && self.pitch == 0.0 {
            return camera;
        }
        let p = Vec3::from_array(camera.position) + Vec3::new(0.0, 0.0, self.eye_dz);
        // The camera looks along its +x with +z up: nose up is a turn by -pitch about +y.
        let r = Quat::from_array(camera.rotation) * Quat::from_rotation_y(-self.pitch);
        Camera { position: p.to_array(), rotation: r.normalize().to_array() }
    }
}

/// Whether a visual randomisation strength is usable: finite and in (0, 1].
pub fn check_strength(strength: f64) -> Result<(), String> {
    if strength.is_finite() && strength > 0.0 && strength <= 1.0 {
        Ok(())
    } else {
        Err(format!("visual randomisation strength must be in (0, 1], got {strength}"))
    }
}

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
/// into `out` (N x 3 x H x W, resized), with the speed bar when `speed_bar`. `looks`: one
/// [`ViewLook`] a car (visual randomisation, camera jitter included), or `None` for the
/// renderer's look. `cameras` is scratch space kept between calls.
pub fn render_batch(
    envs: &VecEnv,
    renderer: &mut crate::BatchRenderer,
    cameras: &mut Vec<Camera>,
    looks: Option<&[ViewLook]>,
    speed_bar: bool,
    out: &mut Vec<u8>,
) -> Result<(), crate::RenderError> {
    cameras_of(envs, cameras);
    if let Some(looks) = looks {
        for (c, l) in cameras.iter_mut().zip(looks) {
            *c = l.jitter(*c);
        }
    }
    out.resize(cameras.len() * renderer.image_bytes(), 0);
    renderer.render_looks(cameras, envs.track_of(), looks, out)?;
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

    #[test]
    fn view_looks_are_deterministic_per_seed_car_and_episode() {
        let a = ViewLook::draw(1, 0, 0, 1.0);
        assert_eq!(a, ViewLook::draw(1, 0, 0, 1.0));
        assert_ne!(a, ViewLook::draw(1, 1, 0, 1.0));
        assert_ne!(a, ViewLook::draw(1, 0, 1, 1.0));
        assert_ne!(a, ViewLook::draw(2, 0, 0, 1.0));
        for i in 0..200 {
            let l = ViewLook::draw(9, i, i / 3, 1.0);
            assert!(l.eye_dz.abs() <= MAX_EYE_JITTER && l.pitch.abs() <= MAX_PITCH_JITTER_DEG.to_radians());
            assert!(l.tint.iter().flatten().all(|&t| (0.0..=2.0).contains(&t)));
        }
        // A weaker strength stays closer to the identity.
        let weak = ViewLook::draw(1, 0, 0, 0.1);
        assert!(weak.eye_dz.abs() <= 0.1 * MAX_EYE_JITTER + 1e-6 && (weak.tint[0][0] - 1.0).abs() < 0.1);
        assert!(check_strength(0.0).is_err() && check_strength(1.5).is_err() && check_strength(f64::NAN).is_err());
        assert!(check_strength(1.0).is_ok());
    }

    #[test]
    fn jitter_raises_the_eye_and_the_nose() {
        let cam = Camera { position: [0.0, 0.0, 1.0], rotation: Quat::IDENTITY.to_array() };
        let l = ViewLook { eye_dz: 0.05, pitch: 0.02, ..ViewLook::IDENTITY };
        let j = l.jitter(cam);
        assert!((j.position[2] - 1.05).abs() < 1e-6);
        let fwd = Quat::from_array(j.rotation) * Vec3::X;
        assert!((fwd.z - 0.02f32.sin()).abs() < 1e-5, "{fwd}");
    }
}
