//! Cameras: the car's eye and orientation, the projection, and which chunks of the track
//! mesh each view draws.

use dirl_sim::Track;
use glam::{DQuat, DVec3, Mat4, Vec3, Vec4};

use crate::scene::Chunk;

/// Chunks farther than this from the eye are not drawn (m); the fog hides the cut.
pub const REACH: f32 = 160.0;
/// The detail parts of chunks (edge lines, red kerb blocks, posts, boards) are drawn only
/// this near (m).
pub const DETAIL_REACH: f32 = 60.0;
/// Near and far clip planes (m).
pub const NEAR: f32 = 0.2;
pub const FAR: f32 = REACH + 120.0;
/// Distance fog: starts, ends (m) and how much of the haze colour it reaches.
pub const FOG_START: f32 = 50.0;
pub const FOG_END: f32 = REACH;
pub const FOG_MAX: f32 = 0.75;

/// A driver's eye: world position and the car's orientation (a unit quaternion x, y, z, w).
/// The camera looks along the rotated +x axis; rotated +z is up and +y is left.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub position: [f32; 3],
    pub rotation: [f32; 4],
}

impl Default for Camera {
    fn default() -> Self {
        Camera { position: [0.0; 3], rotation: [0.0, 0.0, 0.0, 1.0] }
    }
}

impl Camera {
    /// A camera at `position` with the car yawed by `heading` (rad, CCW from +x), pitched by
    /// `pitch` (rad, nose up positive) and rolled by `roll` (rad, left side up positive).
    pub fn from_euler(position: [f32; 3], heading: f64, pitch: f64, roll: f64) -> Self {
        let q = DQuat::from_rotation_z(heading) * DQuat::from_rotation_y(-pitch) * DQuat::from_rotation_x(roll);
        Camera { position, rotation: [q.x as f32, q.y as f32, q.z as f32, q.w as f32] }
    }

    /// A camera on the track: `s` metres from the start, `lateral` metres left of the centre
    /// line, `eye_height` metres above the road, looking along the track, pitched with its
    /// slope and rolled with its banking.
    pub fn on_track(track: &Track, s: f64, lateral: f64, eye_height: f64) -> Self {
        let p = track.pose_at(s);
        let ahead = track.pose_at(s + 0.5);
        let behind = track.pose_at(s - 0.5);
        let slope = ((ahead.z - behind.z) / 1.0).atan();
        let (nx, ny) = (-p.heading.sin(), p.heading.cos());
        let (c, sb) = (p.bank.cos(), p.bank.sin());
        let z = p.z + lateral * p.bank.tan();
        // The eye stands `eye_height` along the car's up axis (tilted by the banking).
        let position = [
            (p.x + nx * (lateral - eye_height * sb)) as f32,
            (p.y + ny * (lateral - eye_height * sb)) as f32,
            (z + eye_height * c) as f32,
        ];
        Camera::from_euler(position, p.heading, slope, p.bank)
    }
}

/// The camera's frame relative to the scene origin, and what the shaders need of it.
#[derive(Clone, Copy, Debug)]
pub(crate) struct ViewFrame {
    pub eye: Vec3,
    pub fwd: Vec3,
    pub left: Vec3,
    pub up: Vec3,
}

/// Checks and normalises a camera, relative to `origin`.
pub(crate) fn frame(cam: &Camera, origin: [f64; 3]) -> Result<ViewFrame, String> {
    if cam.position.iter().any(|v| !v.is_finite()) {
        return Err(format!("position {:?} is not finite", cam.position));
    }
    if cam.rotation.iter().any(|v| !v.is_finite()) {
        return Err(format!("rotation {:?} is not finite", cam.rotation));
    }
    let r = cam.rotation;
    let q = DQuat::from_xyzw(r[0] as f64, r[1] as f64, r[2] as f64, r[3] as f64);
    let norm = q.length();
    if norm < 1e-6 {
        return Err(format!("rotation {:?} is not a unit quaternion (length {norm})", cam.rotation));
    }
    let q = q / norm;
    let eye = DVec3::new(cam.position[0] as f64, cam.position[1] as f64, cam.position[2] as f64)
        - DVec3::from_array(origin);
    let eye = eye.as_vec3();
    if !eye.is_finite() || eye.abs().max_element() > 1.0e6 {
        return Err(format!("position {:?} is too far from the track", cam.position));
    }
    Ok(ViewFrame {
        eye,
        fwd: (q * DVec3::X).as_vec3(),
        left: (q * DVec3::Y).as_vec3(),
        up: (q * DVec3::Z).as_vec3(),
    })
}

/// tan of half the horizontal and vertical fields of view.
pub(crate) fn half_tangents(hfov_deg: f32, width: u32, height: u32) -> (f32, f32) {
    let tx = (hfov_deg.to_radians() / 2.0).tan();
    (tx, tx * height as f32 / width as f32)
}

/// World (relative to the scene origin) -> clip space: a right-handed view looking down -z
/// and a perspective with depth in [0, 1] (wgpu's convention).
pub(crate) fn view_proj(f: &ViewFrame, tx: f32, ty: f32) -> Mat4 {
    let r = -f.left;
    let (u, b) = (f.up, -f.fwd);
    let e = f.eye;
    let view = Mat4::from_cols(
        Vec4::new(r.x, u.x, b.x, 0.0),
        Vec4::new(r.y, u.y, b.y, 0.0),
        Vec4::new(r.z, u.z, b.z, 0.0),
        Vec4::new(-r.dot(e), -u.dot(e), -b.dot(e), 1.0),
    );
    let depth = FAR / (NEAR - FAR);
    let proj = Mat4::from_cols(
        Vec4::new(1.0 / tx, 0.0, 0.0, 0.0),
        Vec4::new(0.0, 1.0 / ty, 0.0, 0.0),
        Vec4::new(0.0, 0.0, depth, -1.0),
        Vec4::new(0.0, 0.0, depth * NEAR, 0.0),
    );
    proj * view
}

/// Appends to `ranges` the index ranges (first, count) of the chunks that `f` draws: main
/// parts whose bounding sphere comes within [`REACH`] of the eye, detail parts within
/// [`DETAIL_REACH`], and, when `frustum`, only chunks whose sphere touches the view frustum
/// (the four side planes and the eye's plane). Neighbouring chunks merge into one range.
/// `detail` is scratch space for the detail ranges.
///
/// Nothing else is left out: chunks of other parts of the track (across a hairpin, the far
/// side of an oval, behind a car that has spun) are drawn as far as those ahead, since their
/// trees, barriers and road show over the barriers and through the fog. Without `frustum`
/// every chunk within reach is drawn whatever the view looks at: the reference that tests
/// compare the culled images against ([`crate::BatchRenderer::set_culling`]).
pub(crate) fn cull(
    f: &ViewFrame,
    tx: f32,
    ty: f32,
    chunks: &[Chunk],
    frustum: bool,
    ranges: &mut Vec<(u32, u32)>,
    detail: &mut Vec<(u32, u32)>,
) {
    detail.clear();
    let right = -f.left;
    let planes = [
        (right - tx * f.fwd).normalize(),
        (-right - tx * f.fwd).normalize(),
        (f.up - ty * f.fwd).normalize(),
        (-f.up - ty * f.fwd).normalize(),
        -f.fwd,
    ];
    let mut main = Merge::new(ranges);
    for c in chunks {
        let d = Vec3::from_array(c.center) - f.eye;
        let near = d.length() - c.radius;
        if near <= REACH && (!frustum || planes.iter().all(|n| n.dot(d) <= c.radius)) {
            main.add(c.first, c.count);
            if near <= DETAIL_REACH {
                detail.push((c.detail_first, c.detail_count));
            }
        }
    }
    main.finish();
    let mut merged = Merge::new(ranges);
    for &(first, count) in detail.iter() {
        merged.add(first, count);
    }
    merged.finish();
}

/// Appends ranges, joining each to the previous one where they touch.
struct Merge<'a> {
    out: &'a mut Vec<(u32, u32)>,
    open: Option<(u32, u32)>,
}

impl<'a> Merge<'a> {
    fn new(out: &'a mut Vec<(u32, u32)>) -> Self {
        Merge { out, open: None }
    }
    fn add(&mut self, first: u32, count: u32) {
        if count == 0 {
            return;
        }
        self.open = match self.open {
            Some((f, c)) if f + c == first => Some((f, c + count)),
            Some(r) => {
                self.out.push(r);
                Some((first, count))
            }
            None => Some((first, count)),
        };
    }
    fn finish(self) {
        if let Some(r) = self.open {
            self.out.push(r);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn on_track_looks_along_the_track() {
        let track = Track::load("dirl-speedway").unwrap();
        let cam = Camera::on_track(&track, 100.0, 0.0, 1.1);
        let f = frame(&cam, [0.0; 3]).unwrap();
        let p = track.pose_at(100.0);
        assert!((f.fwd.x - p.heading.cos() as f32).abs() < 0.05);
        assert!((f.fwd.y - p.heading.sin() as f32).abs() < 0.05);
        assert!(f.up.z > 0.9);
        assert!((f.eye.z - (p.z as f32 + 1.1)).abs() < 0.2);
    }

    #[test]
    fn bad_cameras_are_refused() {
        let mut cam = Camera::default();
        cam.position[0] = f32::NAN;
        assert!(frame(&cam, [0.0; 3]).is_err());
        let cam = Camera { position: [0.0; 3], rotation: [0.0; 4] };
        assert!(frame(&cam, [0.0; 3]).is_err());
    }
}
