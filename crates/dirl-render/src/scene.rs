//! The track as a triangle mesh, built once on the CPU: road, edge lines, kerbs, run-off,
//! barriers and trackside objects, flat-shaded (the light is baked into the vertex colours)
//! and cut into chunks of about [`CHUNK_LENGTH`] metres along the track so that each view
//! draws only the chunks its camera can see.
//!
//! Everything here is deterministic: the same track and appearance give the same mesh, byte
//! for byte. The scene is mirror-symmetric in its layout (objects stand in pairs, kerbs on the
//! inside of curves, sand on the outside of tight ones), so a left curve and its mirror-image
//! right curve look like mirror images (up to the light's direction).

use bytemuck::{Pod, Zeroable};
use dirl_sim::Track;
use dirl_sim::physics::barrier_offsets;
use dirl_sim::track::{BarrierStyle, BorderStyle, CenterPose, Graphic, SegmentLook, SideLook, DEFAULT_WALL_BORDER_HEIGHT};

/// Target length of a chunk along the track (m).
pub const CHUNK_LENGTH: f64 = 20.0;
/// Longest step of the mesh along a straight (m).
const MAX_STEP: f64 = 25.0;
/// Shortest step the elevation refinement makes (m).
const MIN_STEP: f64 = 1.0;
/// Most the road may deviate from a straight line between two cuts (m, height).
const HEIGHT_TOLERANCE: f64 = 0.05;
/// Most turning in one step of a curve (rad).
const MAX_TURN: f64 = 0.1;
/// Length of the red and white kerb blocks (m).
const KERB_BLOCK: f64 = 3.0;
/// Height of the red kerb blocks above the white kerb band (m).
const KERB_LIFT: f64 = 0.02;
/// Height of the edge lines above the asphalt (m).
const LINE_LIFT: f64 = 0.01;
/// Curves tighter than this radius get kerbs on their inside (m).
const KERB_RADIUS: f64 = 250.0;
/// Curves tighter than this radius get sand on their outside (m).
const SAND_RADIUS: f64 = 120.0;
const KERB_WIDTH: f64 = 1.5;
const LINE_WIDTH: f64 = 0.6;
const BARRIER_HEIGHT: f64 = 1.2;
/// Spacing of the pairs of trackside objects along the track (m).
const OBJECT_SPACING: f64 = 30.0;

/// One vertex: world position (relative to the scene origin), its flat-shaded colour, and for
/// the per-view visual randomisation its face's unit normal (`normal[..3]`, x127) and its
/// [`SurfaceClass`] (`normal[3]`).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct Vertex {
    pub position: [f32; 3],
    pub color: [u8; 4],
    pub normal: [i8; 4],
}

/// What a vertex belongs to, for the per-view colour multipliers of the visual randomisation
/// (`crate::batch::ViewLook`): one multiplier a class.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum SurfaceClass {
    /// The road surface (whatever it is made of).
    Road = 0,
    /// Edge lines.
    Line = 1,
    /// Kerbs: the white band and the red blocks.
    Kerb = 2,
    /// Run-off ground (grass, gravel, ...) and flat borders.
    Side = 3,
    /// Sand run-off.
    Sand = 4,
    /// Barriers and low walls.
    Barrier = 5,
    /// Trackside objects: trees, posts, boards.
    Object = 6,
}

/// Number of [`SurfaceClass`]es.
pub const SURFACE_CLASSES: usize = 7;

/// An RGB colour in [0, 1].
pub type Rgb = [f32; 3];

/// The colours and the light of the scene.
#[derive(Clone, Debug, PartialEq)]
pub struct Appearance {
    pub asphalt: Rgb,
    pub line: Rgb,
    pub kerb_red: Rgb,
    pub kerb_white: Rgb,
    pub grass: Rgb,
    pub sand: Rgb,
    pub wall: Rgb,
    pub fence: Rgb,
    pub sky_top: Rgb,
    pub sky_horizon: Rgb,
    /// Colour of the ground beyond the mesh (the background below the horizon).
    pub ground: Rgb,
    pub tree: Rgb,
    pub trunk: Rgb,
    pub post: Rgb,
    pub boards: [Rgb; 4],
    /// Unit vector towards the light (world frame).
    pub light: [f32; 3],
    /// A face lit at angle `a` to the light gets `ambient + (1 - ambient) max(0, cos a)` of
    /// its colour (where `light_rgb` is `None`); with `light_rgb`, the share of the ambient
    /// term (what visual randomisation relights).
    pub ambient: f32,
    /// The ambient and diffuse light per channel, from a track file's `Graphic` section
    /// ([`Appearance::under`]): a face gets `ambient + diffuse max(0, cos a)` of its colour.
    pub light_rgb: Option<(Rgb, Rgb)>,
    /// Colours of the further surfaces a track file may name (see [`MATERIAL_WORDS`]).
    pub concrete: Rgb,
    pub dirt: Rgb,
    pub gravel: Rgb,
    pub snow: Rgb,
    /// Tyre walls.
    pub tires: Rgb,
    /// Straw-bale walls.
    pub straw: Rgb,
    /// Wooden barriers.
    pub wood: Rgb,
}

fn rgb(r: u8, g: u8, b: u8) -> Rgb {
    [r as f32 / 255.0, g as f32 / 255.0, b as f32 / 255.0]
}

fn normalize3(v: [f32; 3]) -> [f32; 3] {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    [v[0] / n, v[1] / n, v[2] / n]
}

/// SplitMix64: a tiny deterministic generator for appearance and object placement.
pub(crate) struct SplitMix(pub u64);

impl SplitMix {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }
    fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.unit()
    }
}

/// What a TORCS surface is made of, as far as its colour goes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Material {
    Asphalt,
    Concrete,
    Dirt,
    Gravel,
    Sand,
    Grass,
    Snow,
    /// Kerbs: red blocks on a white band.
    Kerb,
    /// Concrete walls.
    Wall,
    /// Metal barriers: armco, fences, rails.
    Fence,
    Tires,
    Straw,
    Wood,
    /// Bushes and trees.
    Bushes,
}

/// The surface names of TORCS track files, mapped to what they are by the words in them.
/// TORCS defines the surfaces in `data/tracks/surfaces.xml` (and some files add their own,
/// with textures); dirl reads neither, only the names, which say what a surface is. The
/// table covers every name used by the 38 tracks of Debian's torcs-data.
///
/// A name is matched in two passes. First the words of kerbs and barriers, anywhere in the
/// name, in this table's order (`gcurb-5cm-grass` is a kerb, `tire-wall-e3` tyres,
/// `barrier-wooden` wood): their names often also name the ground they stand on. Then
/// the ground words, of which the one that starts earliest in the name wins:
/// `tar-grass3-r` is asphalt with a grass edge, `dirt-grass` dirt, `grass-border-e2`
/// grass. A name with none of the words (`landscape1`) keeps the renderer's own look for
/// that place (asphalt road, grass side, the barrier's style).
///
/// | words | material | colour (RGB, fixed look) |
/// |---|---|---|
/// | curb, kerb | [`Material::Kerb`] | red 205,32,32 on white 242,242,242 |
/// | tire, tyre | [`Material::Tires`] | 38,38,40 |
/// | straw | [`Material::Straw`] | 214,188,112 |
/// | wood | [`Material::Wood`] | 128,90,56 |
/// | bush | [`Material::Bushes`] | 30,92,38 (the trees' colour) |
/// | wall, pub | [`Material::Wall`] | 190,190,184 |
/// | fence, armco, barrier, metal, wire, rail | [`Material::Fence`] | 120,132,146 |
/// | asphalt, tar, road, pit, bridge | [`Material::Asphalt`] | 96,96,102 |
/// | conc(rete), tile | [`Material::Concrete`] | 168,166,158 |
/// | dirt, mud | [`Material::Dirt`] | 136,102,68 |
/// | gravel | [`Material::Gravel`] | 156,146,128 |
/// | sand | [`Material::Sand`] | 206,186,128 |
/// | grass | [`Material::Grass`] | 72,132,52 |
/// | snow, ice | [`Material::Snow`] | 236,240,245 |
///
/// With `appearance_seed`, every colour is drawn around these ([`Appearance::randomized`]).
pub const MATERIAL_WORDS: &[(&str, Material)] = &[
    ("curb", Material::Kerb),
    ("kerb", Material::Kerb),
    ("tire", Material::Tires),
    ("tyre", Material::Tires),
    ("straw", Material::Straw),
    ("wood", Material::Wood),
    ("bush", Material::Bushes),
    ("wall", Material::Wall),
    ("pub", Material::Wall),
    ("fence", Material::Fence),
    ("armco", Material::Fence),
    ("barrier", Material::Fence),
    ("metal", Material::Fence),
    ("wire", Material::Fence),
    ("rail", Material::Fence),
];

/// The ground words of [`MATERIAL_WORDS`]'s second pass (the earliest in a name wins).
pub const GROUND_WORDS: &[(&str, Material)] = &[
    ("asphalt", Material::Asphalt),
    ("tar", Material::Asphalt),
    ("road", Material::Asphalt),
    ("pit", Material::Asphalt),
    ("bridge", Material::Asphalt),
    ("conc", Material::Concrete),
    ("tile", Material::Concrete),
    ("dirt", Material::Dirt),
    ("mud", Material::Dirt),
    ("gravel", Material::Gravel),
    ("sand", Material::Sand),
    ("grass", Material::Grass),
    ("snow", Material::Snow),
    ("ice", Material::Snow),
];

/// What the surface `name` is made of (see [`MATERIAL_WORDS`]); `None` when its name does
/// not say.
pub fn classify_surface(name: &str) -> Option<Material> {
    let name = name.to_ascii_lowercase();
    if let Some(&(_, m)) = MATERIAL_WORDS.iter().find(|(w, _)| name.contains(w)) {
        return Some(m);
    }
    GROUND_WORDS.iter().filter_map(|&(w, m)| name.find(w).map(|at| (at, m))).min_by_key(|&(at, _)| at).map(|(_, m)| m)
}

impl Appearance {
    /// The colour of `material`.
    pub fn material(&self, material: Material) -> Rgb {
        match material {
            Material::Asphalt => self.asphalt,
            Material::Concrete => self.concrete,
            Material::Dirt => self.dirt,
            Material::Gravel => self.gravel,
            Material::Sand => self.sand,
            Material::Grass => self.grass,
            Material::Snow => self.snow,
            Material::Kerb => self.kerb_white,
            Material::Wall => self.wall,
            Material::Fence => self.fence,
            Material::Tires => self.tires,
            Material::Straw => self.straw,
            Material::Wood => self.wood,
            Material::Bushes => self.tree,
        }
    }
}

fn jitter(c: Rgb, rng: &mut SplitMix, amount: f32) -> Rgb {
    let scale = rng.range(1.0 - amount, 1.0 + amount);
    let mut out = [0.0; 3];
    for (o, v) in out.iter_mut().zip(c) {
        *o = (v * scale * rng.range(1.0 - amount / 2.0, 1.0 + amount / 2.0)).clamp(0.0, 1.0);
    }
    out
}

impl Appearance {
    /// The fixed TORCS-like look.
    pub fn torcs() -> Self {
        Appearance {
            asphalt: rgb(96, 96, 102),
            line: rgb(238, 238, 238),
            kerb_red: rgb(205, 32, 32),
            kerb_white: rgb(242, 242, 242),
            grass: rgb(72, 132, 52),
            sand: rgb(206, 186, 128),
            wall: rgb(190, 190, 184),
            fence: rgb(120, 132, 146),
            sky_top: rgb(62, 112, 196),
            sky_horizon: rgb(188, 212, 236),
            ground: rgb(66, 118, 48),
            tree: rgb(30, 92, 38),
            trunk: rgb(104, 72, 42),
            post: rgb(244, 244, 244),
            boards: [rgb(32, 64, 184), rgb(232, 200, 30), rgb(204, 44, 44), rgb(240, 240, 240)],
            light: normalize3([0.35, 0.25, 0.9]),
            ambient: 0.55,
            light_rgb: None,
            concrete: rgb(168, 166, 158),
            dirt: rgb(136, 102, 68),
            gravel: rgb(156, 146, 128),
            snow: rgb(236, 240, 245),
            tires: rgb(38, 38, 40),
            straw: rgb(214, 188, 112),
            wood: rgb(128, 90, 56),
        }
    }

    /// The TORCS-like look with colours and light drawn from `seed` (domain randomisation).
    pub fn randomized(seed: u64) -> Self {
        let mut rng = SplitMix(seed ^ 0xD1B5_4A32_D192_ED03);
        let base = Self::torcs();
        let grey = rng.range(0.25, 0.5);
        let tint = [rng.range(0.95, 1.05), rng.range(0.95, 1.05), rng.range(0.95, 1.1)];
        let asphalt = [grey * tint[0], grey * tint[1], grey * tint[2]];
        // Grass from yellow-green to blue-green, light to dark.
        let g = rng.range(0.35, 0.6);
        let grass = [g * rng.range(0.4, 0.9), g, g * rng.range(0.25, 0.6)];
        let sky_top = [rng.range(0.15, 0.4), rng.range(0.35, 0.55), rng.range(0.6, 0.9)];
        let haze = rng.range(0.65, 0.85);
        let sky_horizon = [haze, (haze + 0.07).min(1.0), (haze + 0.15).min(1.0)];
        let az = rng.range(0.0, std::f32::consts::TAU);
        let el = rng.range(0.6, 1.35);
        let light = [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()];
        Appearance {
            asphalt,
            line: jitter(base.line, &mut rng, 0.05),
            kerb_red: jitter(base.kerb_red, &mut rng, 0.15),
            kerb_white: jitter(base.kerb_white, &mut rng, 0.05),
            grass,
            sand: jitter(base.sand, &mut rng, 0.15),
            wall: jitter(base.wall, &mut rng, 0.15),
            fence: jitter(base.fence, &mut rng, 0.2),
            sky_top,
            sky_horizon,
            ground: [grass[0] * 0.92, grass[1] * 0.9, grass[2] * 0.92],
            tree: jitter(base.tree, &mut rng, 0.25),
            trunk: jitter(base.trunk, &mut rng, 0.2),
            post: jitter(base.post, &mut rng, 0.05),
            boards: [
                jitter(base.boards[0], &mut rng, 0.3),
                jitter(base.boards[1], &mut rng, 0.3),
                jitter(base.boards[2], &mut rng, 0.3),
                jitter(base.boards[3], &mut rng, 0.1),
            ],
            light,
            ambient: rng.range(0.45, 0.65),
            light_rgb: None,
            // Drawn after every colour above, so that those stay as they were before these
            // existed (the same seed gives the built-in tracks the same look).
            concrete: jitter(base.concrete, &mut rng, 0.15),
            dirt: jitter(base.dirt, &mut rng, 0.2),
            gravel: jitter(base.gravel, &mut rng, 0.15),
            snow: jitter(base.snow, &mut rng, 0.05),
            tires: jitter(base.tires, &mut rng, 0.2),
            straw: jitter(base.straw, &mut rng, 0.15),
            wood: jitter(base.wood, &mut rng, 0.2),
        }
    }
}

/// The background colour of the TORCS files that this module's fixed look stands for: the most
/// common one in torcs-data (g-track-1, aalborg, michigan, ...). A file's `background color`
/// scales the sky by its ratio to this.
pub const REFERENCE_BACKGROUND: Rgb = [0.5, 0.5, 0.55];
/// The light of those files (`ambient color` 0.2, `diffuse color` 1): under it a face gets
/// the fixed look's shading.
pub const REFERENCE_AMBIENT: f32 = 0.2;
pub const REFERENCE_DIFFUSE: f32 = 1.0;
/// OpenGL's global ambient light (`GL_LIGHT_MODEL_AMBIENT`'s default, 0.2), which TORCS's
/// fixed-function lighting adds to its light's ambient colour.
pub const GL_GLOBAL_AMBIENT: f32 = 0.2;

impl Appearance {
    /// This look under a track file's `Graphic` section, scaled so that the
    /// [`REFERENCE_BACKGROUND`], [`REFERENCE_AMBIENT`] and [`REFERENCE_DIFFUSE`] give it
    /// unchanged; what the file does not give stays as it is (the built-in tracks have no
    /// such section and keep their look):
    /// - the sky (top and horizon, and with the horizon the fog) times `background color` /
    ///   [`REFERENCE_BACKGROUND`], per channel;
    /// - the light's direction: towards `light position`;
    /// - the light per channel, as TORCS's fixed-function lighting adds it up:
    ///   `(GL_GLOBAL_AMBIENT + ambient color) * s_a + diffuse color * s_d * max(0, cos a)`,
    ///   `s_a`, `s_d` such that the reference light gives this look's `ambient` and `1 - ambient`;
    /// - the background ground (below the horizon) times the change of the light on a level face.
    pub fn under(&self, g: &Graphic) -> Appearance {
        let mut a = self.clone();
        if let Some(bg) = g.background {
            let scale = |c: Rgb| [0, 1, 2].map(|i| (c[i] * bg[i] / REFERENCE_BACKGROUND[i]).clamp(0.0, 1.0));
            a.sky_top = scale(a.sky_top);
            a.sky_horizon = scale(a.sky_horizon);
        }
        if let Some([x, y, z]) = g.light_position {
            let n = (x * x + y * y + z * z).sqrt();
            if n > 0.0 {
                a.light = [(x / n) as f32, (y / n) as f32, (z / n) as f32];
            }
        }
        if g.ambient.is_some() || g.diffuse.is_some() {
            let ambient = g.ambient.unwrap_or(Graphic::TORCS_AMBIENT);
            let diffuse = g.diffuse.unwrap_or(Graphic::TORCS_DIFFUSE);
            let s_a = self.ambient / (GL_GLOBAL_AMBIENT + REFERENCE_AMBIENT);
            let s_d = (1.0 - self.ambient) / REFERENCE_DIFFUSE;
            let amb = ambient.map(|v| s_a * (GL_GLOBAL_AMBIENT + v));
            let dif = diffuse.map(|v| s_d * v);
            let (ma, md) = ((amb[0] + amb[1] + amb[2]) / 3.0, (dif[0] + dif[1] + dif[2]) / 3.0);
            a.ambient = if ma + md > 0.0 { ma / (ma + md) } else { 1.0 };
            a.light_rgb = Some((amb, dif));
        }
        let (before, after) = (self.level_light(), a.level_light());
        if after != before {
            a.ground = [0, 1, 2].map(|i| (a.ground[i] * after[i] / before[i].max(1e-3)).clamp(0.0, 1.0));
        }
        a
    }

    /// How much of its colour a face lit at `cos` (the cosine of its angle to the light) gets,
    /// per channel.
    pub fn light_at(&self, cos: f32) -> Rgb {
        let c = cos.max(0.0);
        match self.light_rgb {
            None => [self.ambient + (1.0 - self.ambient) * c; 3],
            Some((amb, dif)) => [0, 1, 2].map(|i| amb[i] + dif[i] * c),
        }
    }

    /// The light on a level face.
    fn level_light(&self) -> Rgb {
        self.light_at(self.light[2])
    }
}

/// A piece of the mesh: the indices `first..first + count` of the index buffer (drawn at
/// any distance), `detail_first..detail_first + detail_count` (drawn only within
/// [`crate::view::DETAIL_REACH`]: edge lines, red kerb blocks, posts and boards, all too
/// small to see farther away at 64x64), and a bounding sphere for culling.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Chunk {
    pub first: u32,
    pub count: u32,
    pub detail_first: u32,
    pub detail_count: u32,
    pub center: [f32; 3],
    pub radius: f32,
    /// The stretch of track it covers (m from the start).
    pub s0: f32,
    pub s1: f32,
}

/// The whole track mesh.
#[derive(Clone, Debug)]
pub struct SceneMesh {
    /// Subtracted from world positions to keep the f32 coordinates small (world frame, m).
    pub origin: [f64; 3],
    /// The vertices (a quad's four corners are shared by its two triangles).
    pub vertices: Vec<Vertex>,
    /// Triangle list: first every chunk's main part, in track order, then every chunk's
    /// detail part, in track order (so neighbouring chunks draw as one range).
    pub indices: Vec<u32>,
    pub chunks: Vec<Chunk>,
}

impl SceneMesh {
    pub fn triangles(&self) -> usize {
        self.indices.len() / 3
    }
}

type P3 = [f64; 3];

fn sub(a: P3, b: P3) -> P3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn cross(a: P3, b: P3) -> P3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
fn dot(a: P3, b: P3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// A point on the (banked) road plane of `p`, `lateral` metres left of the centre line and
/// `up` metres above the surface.
fn surface(p: &CenterPose, lateral: f64, up: f64) -> P3 {
    let (nx, ny) = (-p.heading.sin(), p.heading.cos());
    [p.x + nx * lateral, p.y + ny * lateral, p.z + lateral * p.bank.tan() + up]
}

struct Builder<'a> {
    look: &'a Appearance,
    origin: P3,
    vertices: Vec<Vertex>,
    indices: Vec<u32>,
    detail: Vec<Vertex>,
    detail_indices: Vec<u32>,
    /// Whether pushes go to the detail part.
    to_detail: bool,
    /// The class of what is being pushed.
    class: SurfaceClass,
}

impl Builder<'_> {
    fn shade(&self, color: Rgb, normal: P3) -> [u8; 4] {
        let l = self.look.light;
        let n = normal;
        let len = dot(n, n).sqrt();
        let ndl = if len > 0.0 { (dot(n, [l[0] as f64, l[1] as f64, l[2] as f64]) / len) as f32 } else { 0.0 };
        let c = |v: f32, k: f32| ((v * k).clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
        match self.look.light_rgb {
            None => {
                let k = self.look.ambient + (1.0 - self.look.ambient) * ndl.max(0.0);
                [c(color[0], k), c(color[1], k), c(color[2], k), 255]
            }
            Some(_) => {
                let k = self.look.light_at(ndl);
                [c(color[0], k[0]), c(color[1], k[1]), c(color[2], k[2]), 255]
            }
        }
    }

    /// Adds a vertex with the face normal `n` (any length), returns its index (within its part).
    fn push(&mut self, p: P3, color: [u8; 4], n: P3) -> u32 {
        let o = self.origin;
        let len = dot(n, n).sqrt();
        let q = |v: f64| if len > 0.0 { (v / len * 127.0).round() as i8 } else { 0 };
        let normal = [q(n[0]), q(n[1]), q(n[2]), self.class as i8];
        let target = if self.to_detail { &mut self.detail } else { &mut self.vertices };
        let index = target.len() as u32;
        target.push(Vertex {
            position: [(p[0] - o[0]) as f32, (p[1] - o[1]) as f32, (p[2] - o[2]) as f32],
            color,
            normal,
        });
        index
    }

    /// A flat-shaded triangle; `toward` is a direction the normal should face.
    fn tri(&mut self, a: P3, b: P3, c: P3, color: Rgb, toward: P3) {
        let mut n = cross(sub(b, a), sub(c, a));
        if dot(n, toward) < 0.0 {
            n = [-n[0], -n[1], -n[2]];
        }
        let col = self.shade(color, n);
        let ia = self.push(a, col, n);
        let ib = self.push(b, col, n);
        let ic = self.push(c, col, n);
        self.triangle_indices(&[ia, ib, ic]);
    }

    /// A quad a-b-c-d (in order around it) as two triangles with one shade.
    fn quad(&mut self, a: P3, b: P3, c: P3, d: P3, color: Rgb, toward: P3) {
        let mut n = cross(sub(c, a), sub(d, b));
        if dot(n, toward) < 0.0 {
            n = [-n[0], -n[1], -n[2]];
        }
        let col = self.shade(color, n);
        let [ia, ib, ic, id] = [a, b, c, d].map(|p| self.push(p, col, n));
        self.triangle_indices(&[ia, ib, ic, ia, ic, id]);
    }

    fn triangle_indices(&mut self, idx: &[u32]) {
        let target = if self.to_detail { &mut self.detail_indices } else { &mut self.indices };
        target.extend_from_slice(idx);
    }

    /// An upright panel centred at `base` (on the ground), `half_width` to each side along
    /// `heading` (so it faces the road), from `bottom` to `top` above the ground; seen from
    /// both sides (no back-face culling), shaded as facing `toward`.
    #[allow(clippy::too_many_arguments)]
    fn panel(&mut self, base: P3, heading: f64, half_width: f64, bottom: f64, top: f64, color: Rgb, toward: P3) {
        let (c, s) = (heading.cos(), heading.sin());
        let at = |a: f64, z: f64| [base[0] + a * c, base[1] + a * s, base[2] + z];
        self.quad(at(-half_width, bottom), at(half_width, bottom), at(half_width, top), at(-half_width, top), color, toward);
    }

    /// A tree: a trunk panel facing the road and a four-sided pyramid crown.
    fn tree(&mut self, base: P3, heading: f64, size: f64, toward: P3) {
        self.class = SurfaceClass::Object;
        let look = self.look.clone();
        let crown_bottom = 1.4 * size;
        self.panel(base, heading, 0.25 * size, 0.0, crown_bottom + 0.2, look.trunk, toward);
        let h = heading + std::f64::consts::FRAC_PI_4;
        let (c, s) = (h.cos(), h.sin());
        let r = 1.6 * size;
        let corner = |a: f64, b: f64| [base[0] + r * (a * c - b * s), base[1] + r * (a * s + b * c), base[2] + crown_bottom];
        let apex = [base[0], base[1], base[2] + 6.0 * size];
        let ring = [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)];
        for k in 0..4 {
            let (a0, b0) = ring[k];
            let (a1, b1) = ring[(k + 1) % 4];
            let out = [(a0 + a1) * c - (b0 + b1) * s, (a0 + a1) * s + (b0 + b1) * c, 0.6];
            self.tri(corner(a0, b0), corner(a1, b1), apex, look.tree, out);
        }
    }
}

/// Where the mesh is cut along the track: every piece boundary, and steps within a piece no
/// longer than [`MAX_STEP`], turning at most [`MAX_TURN`], and short enough that the
/// elevation and banking between two cuts are close to linear. Returns the sample
/// distances, first 0, last the track length.
fn sample_points(track: &Track) -> Vec<f64> {
    let len = track.length();
    let half = track.width() / 2.0;
    let mut out = Vec::new();
    // Height error of the linear road between a and b, at its middle and edges (m).
    let bend = |a: f64, b: f64| {
        let (pa, pb, pm) = (track.pose_at(a), track.pose_at(b), track.pose_at(0.5 * (a + b)));
        let dz = pm.z - 0.5 * (pa.z + pb.z);
        let db = pm.bank.tan() - 0.5 * (pa.bank.tan() + pb.bank.tan());
        dz.abs() + half * db.abs()
    };
    fn split(a: f64, b: f64, out: &mut Vec<f64>, bend: &dyn Fn(f64, f64) -> f64) {
        if b - a > 2.0 * MIN_STEP && bend(a, b) > HEIGHT_TOLERANCE {
            let m = 0.5 * (a + b);
            split(a, m, out, bend);
            split(m, b, out, bend);
        } else {
            out.push(a);
        }
    }
    for piece in &track.geometry.pieces {
        let k = piece.curvature.abs();
        let mut step = MAX_STEP;
        if k > 0.0 {
            step = step.min(MAX_TURN / k);
        }
        let n = (piece.length / step).ceil().max(1.0) as usize;
        for i in 0..n {
            let a = piece.s0 + piece.length * i as f64 / n as f64;
            let b = piece.s0 + piece.length * (i + 1) as f64 / n as f64;
            split(a, b.min(len), &mut out, &bend);
        }
    }
    out.push(len);
    out.sort_by(f64::total_cmp);
    out.dedup_by(|a, b| (*a - *b).abs() < 1e-6);
    out
}

/// How a side looks along one step: what lies between the road edge and the barrier.
#[derive(Clone, Copy, Debug, PartialEq)]
struct SideStep {
    /// The border next to the road, if any: its style, width (m), height (m) and colour.
    border: Option<(BorderStyle, f64, f64, Rgb)>,
    /// The run-off beyond it.
    ground: Rgb,
    /// The barrier's face and its height (m).
    barrier: Rgb,
    barrier_height: f64,
}

/// What lies across the track along one step.
struct StepLook {
    road: Rgb,
    /// Whether the road has white edge lines (paved roads only).
    lines: bool,
    left: SideStep,
    right: SideStep,
}

/// Darkening of a side whose surface is the road's, so that the road's edge stays visible.
const SAME_AS_ROAD_SHADE: f32 = 0.85;

impl StepLook {
    /// The look of a step in the segment whose file look is `seg`, at curvature `k`.
    /// Where the file names nothing, the fixed rules stand: kerbs on the inside of curves
    /// tighter than [`KERB_RADIUS`] (only on paved roads of tracks whose file gives no
    /// borders at all),
    /// sand on the outside of curves tighter than [`SAND_RADIUS`], grass elsewhere, walls
    /// or fences as physics has them (`wall`).
    fn new(track: &Track, look: &Appearance, seg: Option<&SegmentLook>, k: f64, wall: (bool, bool)) -> Self {
        let named = |i: Option<u16>| i.and_then(|i| track.look.surfaces.get(i as usize)).and_then(|n| classify_surface(n));
        let default = SegmentLook::default();
        let seg = seg.unwrap_or(&default);
        let road_material = named(seg.road).unwrap_or(Material::Asphalt);
        let paved = matches!(road_material, Material::Asphalt | Material::Concrete);
        let side = |s: &SideLook, legacy_kerb: bool, legacy_sand: bool, wall: bool| {
            let border = match s.border {
                Some(b) => {
                    let color = match b.style {
                        BorderStyle::Curb => look.kerb_white,
                        BorderStyle::Wall => named(b.surface).map_or(look.wall, |m| look.material(m)),
                        BorderStyle::Plan => named(b.surface).map_or(look.grass, |m| look.material(m)),
                    };
                    Some((b.style, b.width as f64, b.height as f64, color))
                }
                None if legacy_kerb && paved && !track.look.has_borders => {
                    Some((BorderStyle::Curb, KERB_WIDTH, 0.0, look.kerb_white))
                }
                None => None,
            };
            let ground = match named(s.surface) {
                Some(m) if m == road_material => look.material(m).map(|c| c * SAME_AS_ROAD_SHADE),
                Some(m) => look.material(m),
                None if s.surface.is_none() && legacy_sand => look.sand,
                None => look.grass,
            };
            let barrier = match (named(s.barrier_surface), s.barrier_style) {
                (Some(m), _) => look.material(m),
                (None, Some(BarrierStyle::Wall)) => look.wall,
                (None, Some(BarrierStyle::Fence)) => look.fence,
                (None, None) if wall => look.wall,
                (None, None) => look.fence,
            };
            let barrier_height = s.barrier_height.map_or(BARRIER_HEIGHT, |h| (h as f64).clamp(0.2, 10.0));
            SideStep { border, ground, barrier, barrier_height }
        };
        StepLook {
            road: look.material(road_material),
            lines: paved,
            left: side(&seg.left, k > 1.0 / KERB_RADIUS, k < -1.0 / SAND_RADIUS, wall.0),
            right: side(&seg.right, k < -1.0 / KERB_RADIUS, k > 1.0 / SAND_RADIUS, wall.1),
        }
    }
}

/// Builds the mesh of `track` in `look`.
pub fn build(track: &Track, look: &Appearance) -> SceneMesh {
    let first = track.pose_at(0.0);
    let origin = [first.x, first.y, first.z];
    let mut b = Builder {
        look,
        origin,
        vertices: Vec::new(),
        indices: Vec::new(),
        detail: Vec::new(),
        detail_indices: Vec::new(),
        to_detail: false,
        class: SurfaceClass::Road,
    };
    let len = track.length();
    let closed = track.closure_gap() < 1.0;
    let samples = sample_points(track);
    let half = track.width() / 2.0;
    let poses: Vec<CenterPose> = samples
        .iter()
        .map(|&s| if s >= len { if closed { track.pose_at(0.0) } else { track.pose_at(len - 1e-6) } } else { track.pose_at(s) })
        .collect();

    // Trackside objects, by the step they stand in. Pairs every OBJECT_SPACING metres; a
    // pair is dropped where it would stand on another part of the track.
    let n_objects = (len / OBJECT_SPACING).floor() as usize;
    let mut objects: Vec<(f64, u64)> = Vec::with_capacity(n_objects);
    for k in 0..n_objects {
        let mut rng = SplitMix(0x005E_ED0B_1EC7 ^ (k as u64).wrapping_mul(0x9E37_79B9));
        let h = rng.next_u64();
        let s = (k as f64 + 0.5) * OBJECT_SPACING;
        objects.push((s, h));
    }
    let mut next_object = 0;

    let mut chunks = Vec::new();
    let mut chunk_start = Starts::default();
    let mut chunk_start_s = 0.0;
    let nsteps = poses.len() - 1;
    for i in 0..nsteps {
        let (p0, p1) = (&poses[i], &poses[i + 1]);
        let mid = track.pose_at(0.5 * (samples[i] + samples[i + 1]));
        let seg = track.look.segments.get(mid.segment);
        let step = StepLook::new(track, look, seg, mid.curvature, (p0.left_wall, p0.right_wall));
        cross_section(&mut b, track, p0, p1, half, &step);
        for (sign, side) in [(1.0, &step.left), (-1.0, &step.right)] {
            if let Some((BorderStyle::Curb, width, _, _)) = side.border {
                b.to_detail = true;
                kerb_blocks(&mut b, track, samples[i], samples[i + 1], half, sign, width);
                b.to_detail = false;
            }
        }

        // Objects whose s falls in this step.
        while next_object < objects.len() && objects[next_object].0 < samples[i + 1] {
            let (s, h) = objects[next_object];
            next_object += 1;
            place_pair(&mut b, track, s, h);
        }

        let end_s = samples[i + 1];
        if end_s - chunk_start_s >= CHUNK_LENGTH - 1e-6 || i + 1 == nsteps {
            chunks.push(make_chunk(&b, &chunk_start, chunk_start_s, end_s));
            chunk_start = Starts::of(&b);
            chunk_start_s = end_s;
        }
    }
    let (main_vertices, main_indices) = (b.vertices.len() as u32, b.indices.len() as u32);
    for c in &mut chunks {
        c.detail_first += main_indices;
    }
    let mut vertices = b.vertices;
    vertices.extend_from_slice(&b.detail);
    let mut indices = b.indices;
    indices.extend(b.detail_indices.iter().map(|i| i + main_vertices));
    SceneMesh { origin, vertices, indices, chunks }
}

/// Where a chunk starts in each of the builder's lists.
#[derive(Default)]
struct Starts {
    vertex: usize,
    index: usize,
    detail_vertex: usize,
    detail_index: usize,
}

impl Starts {
    fn of(b: &Builder) -> Self {
        Starts { vertex: b.vertices.len(), index: b.indices.len(), detail_vertex: b.detail.len(), detail_index: b.detail_indices.len() }
    }
}

fn make_chunk(b: &Builder, start: &Starts, s0: f64, s1: f64) -> Chunk {
    let (main, detail) = (&b.vertices[start.vertex..], &b.detail[start.detail_vertex..]);
    let vs = || main.iter().chain(detail.iter());
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for v in vs() {
        for a in 0..3 {
            lo[a] = lo[a].min(v.position[a]);
            hi[a] = hi[a].max(v.position[a]);
        }
    }
    let center = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0, (lo[2] + hi[2]) / 2.0];
    let mut r2 = 0.0f32;
    for v in vs() {
        let d: f32 = (0..3).map(|a| (v.position[a] - center[a]).powi(2)).sum();
        r2 = r2.max(d);
    }
    Chunk {
        first: start.index as u32,
        count: (b.indices.len() - start.index) as u32,
        detail_first: start.detail_index as u32,
        detail_count: (b.detail_indices.len() - start.detail_index) as u32,
        center,
        radius: r2.sqrt() + 0.01,
        s0: s0 as f32,
        s1: s1 as f32,
    }
}

/// Bands across the track from the right barrier to the left one, quads between two poses.
fn cross_section(b: &mut Builder, track: &Track, p0: &CenterPose, p1: &CenterPose, half: f64, step: &StepLook) {
    let look = b.look.clone();
    let up = [0.0, 0.0, 1.0];
    let (bl0, br0) = barrier_offsets(track, p0);
    let (bl1, br1) = barrier_offsets(track, p1);
    let band = |b: &mut Builder, l0: f64, l1: f64, m0: f64, m1: f64, color: Rgb| {
        // l: lateral at p0 (inner, outer), m: at p1.
        b.quad(surface(p0, l0, 0.0), surface(p0, l1, 0.0), surface(p1, m1, 0.0), surface(p1, m0, 0.0), color, up);
    };
    let inner = half - LINE_WIDTH;
    // Road, and its edge lines a little above it (detail).
    b.class = SurfaceClass::Road;
    band(b, -half, half, -half, half, step.road);
    if step.lines {
        b.class = SurfaceClass::Line;
        b.to_detail = true;
        let line = |b: &mut Builder, l0: f64, l1: f64| {
            let at = |p: &CenterPose, l: f64| surface(p, l, LINE_LIFT);
            b.quad(at(p0, l0), at(p0, l1), at(p1, l1), at(p1, l0), look.line, up);
        };
        line(b, inner, half);
        line(b, -half, -inner);
        b.to_detail = false;
    }
    // Each side: border (kerb, flat band or low wall), then run-off out to the barrier.
    let side = |b: &mut Builder, sign: f64, s: &SideStep, bar0: f64, bar1: f64| {
        let (w0, w1) = ((bar0.abs() - half).max(0.0), (bar1.abs() - half).max(0.0));
        let toward_road = {
            let (nx, ny) = (-p0.heading.sin(), p0.heading.cos());
            [-sign * nx, -sign * ny, 0.0]
        };
        let mut l0 = half;
        let mut l1 = half;
        if let Some((style, width, height, color)) = s.border {
            // The border lies between the road edge and the side, where physics has it (the
            // barrier stands beyond both); `min` only guards against rounding.
            let (k0, k1) = (half + width.min(w0), half + width.min(w1));
            b.class = match style {
                BorderStyle::Curb => SurfaceClass::Kerb,
                BorderStyle::Wall => SurfaceClass::Barrier,
                BorderStyle::Plan => SurfaceClass::Side,
            };
            if style == BorderStyle::Wall {
                let h = if height > 0.0 { height } else { DEFAULT_WALL_BORDER_HEIGHT };
                let (e0, e1) = (|z| surface(p0, sign * half, z), |z| surface(p1, sign * half, z));
                b.quad(e0(0.0), e1(0.0), e1(h), e0(h), color, toward_road);
                let top = |p: &CenterPose, l: f64| surface(p, sign * l, h);
                b.quad(top(p0, l0), top(p0, k0), top(p1, k1), top(p1, l1), color, up);
            } else {
                band(b, sign * l0, sign * k0, sign * l1, sign * k1, color);
            }
            l0 = k0;
            l1 = k1;
        }
        if half + w0 > l0 + 1e-3 || half + w1 > l1 + 1e-3 {
            b.class = if s.ground == look.sand { SurfaceClass::Sand } else { SurfaceClass::Side };
            band(b, sign * l0, sign * (half + w0), sign * l1, sign * (half + w1), s.ground);
        }
        // The barrier's face towards the road.
        let (o0, o1) = (sign * (half + w0), sign * (half + w1));
        let h = s.barrier_height;
        b.class = SurfaceClass::Barrier;
        b.quad(surface(p0, o0, 0.0), surface(p1, o1, 0.0), surface(p1, o1, h), surface(p0, o0, h), s.barrier, toward_road);
    };
    side(b, 1.0, &step.left, bl0, bl1);
    side(b, -1.0, &step.right, br0, br1);
}

/// Red kerb blocks, every other [`KERB_BLOCK`] metres of `s` (a grid over the whole
/// track), laid a little above the white kerb band (`width` metres) of the steps between
/// `s0` and `s1`.
#[allow(clippy::too_many_arguments)]
fn kerb_blocks(b: &mut Builder, track: &Track, s0: f64, s1: f64, half: f64, sign: f64, width: f64) {
    let color = b.look.kerb_red;
    b.class = SurfaceClass::Kerb;
    let mut j = (s0 / KERB_BLOCK).floor() as i64;
    loop {
        let (a, e) = (j as f64 * KERB_BLOCK, (j + 1) as f64 * KERB_BLOCK);
        if a >= s1 {
            break;
        }
        if j % 2 == 0 {
            let (a, e) = (a.max(s0), e.min(s1));
            if e - a > 0.05 {
                let (pa, pe) = (track.pose_at(a), track.pose_at(e));
                let (wa, we) = (barrier_offsets(track, &pa), barrier_offsets(track, &pe));
                let room = |w: (f64, f64)| if sign > 0.0 { w.0 - half } else { -w.1 - half };
                let (ka, ke) = (half + width.min(room(wa)), half + width.min(room(we)));
                b.quad(
                    surface(&pa, sign * half, KERB_LIFT),
                    surface(&pa, sign * ka, KERB_LIFT),
                    surface(&pe, sign * ke, KERB_LIFT),
                    surface(&pe, sign * half, KERB_LIFT),
                    color,
                    [0.0, 0.0, 1.0],
                );
            }
        }
        j += 1;
    }
}

/// A pair of trackside objects at `s`, one behind each barrier, mirror images of each other.
fn place_pair(b: &mut Builder, track: &Track, s: f64, h: u64) {
    let p = track.pose_at(s);
    let (bl, br) = barrier_offsets(track, &p);
    let kind = h % 8;
    let extra = 1.0 + ((h >> 8) % 6) as f64; // 1..6 m behind the barrier
    let size = 0.8 + ((h >> 16) % 5) as f64 * 0.12;
    let board_color = b.look.boards[((h >> 24) % 4) as usize];
    for (sign, bar) in [(1.0, bl), (-1.0, br)] {
        let (lat, ok) = match kind {
            // Trees stand further out, posts and boards right behind the barrier.
            0..=3 => (bar + sign * (extra + 1.5 * size), true),
            _ => (bar + sign * 1.0, true),
        };
        if !ok || !clear_of_track(track, &p, lat) {
            continue;
        }
        let base = surface(&p, lat, 0.0);
        // Objects stand level: put them on the height of the road edge at that side.
        let base = [base[0], base[1], p.z + bar * p.bank.tan()];
        // Panels face the road.
        let toward = [p.heading.sin() * sign, -p.heading.cos() * sign, 0.0];
        match kind {
            0..=3 => b.tree(base, p.heading, size, toward),
            4 | 5 => {
                b.class = SurfaceClass::Object;
                b.to_detail = true;
                b.panel(base, p.heading, 0.15, 0.0, 1.3, b.look.post, toward);
                b.to_detail = false;
            }
            _ => {
                b.class = SurfaceClass::Object;
                b.to_detail = true;
                b.panel(base, p.heading, 2.2, 0.0, 2.0, board_color, toward);
                b.to_detail = false;
            }
        }
    }
}

/// Whether a point `lat` metres left of the centre at `p` stays clear of every part of the
/// track (between its barriers plus a margin).
fn clear_of_track(track: &Track, p: &CenterPose, lat: f64) -> bool {
    let q = surface(p, lat, 0.0);
    let loc = track.locate(q[0], q[1], q[2], None);
    if (loc.s - p.s).abs() < 1.0 || (loc.s - p.s).abs() > track.length() - 1.0 {
        // Nearest to its own station: it is beyond its own barrier by construction.
        return true;
    }
    let other = track.pose_at(loc.s);
    let (bl, br) = barrier_offsets(track, &other);
    !(loc.lateral < bl + 3.0 && loc.lateral > br - 3.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mesh_is_deterministic_and_chunked() {
        let track = Track::load("dirl-technical").unwrap();
        let a = build(&track, &Appearance::torcs());
        let b = build(&track, &Appearance::torcs());
        assert_eq!(a.vertices, b.vertices);
        assert_eq!(a.indices, b.indices);
        assert!(a.indices.iter().all(|&i| (i as usize) < a.vertices.len()));
        assert!(a.chunks.len() > 50);
        let total: u32 = a.chunks.iter().map(|c| c.count + c.detail_count).sum();
        assert_eq!(total as usize, a.indices.len());
        let (mut next, mut next_detail) = (0, a.chunks[0].detail_first);
        for c in &a.chunks {
            assert_eq!(c.first, next);
            assert_eq!(c.detail_first, next_detail);
            assert_eq!(c.count % 3, 0);
            assert_eq!(c.detail_count % 3, 0);
            next += c.count;
            next_detail += c.detail_count;
        }
        assert_eq!(next, a.chunks[0].detail_first);
    }

    #[test]
    fn surface_names_say_what_they_are() {
        use Material::*;
        let cases = [
            ("dirt", Some(Dirt)),
            ("dirt-b", Some(Dirt)),
            ("dirt-grass", Some(Dirt)),
            ("newdirt2", Some(Dirt)),
            ("asphalt2-lines", Some(Asphalt)),
            ("tar-grass3-r", Some(Asphalt)),
            ("rroad", Some(Asphalt)),
            ("as-pits", Some(Asphalt)),
            ("gconcrete", Some(Concrete)),
            ("g-conc-r", Some(Concrete)),
            ("side-sand", Some(Sand)),
            ("border-gravel-start-e2", Some(Gravel)),
            ("grass-border-start-e2", Some(Grass)),
            ("ggrass2", Some(Grass)),
            ("gcurb-5cm-grass", Some(Kerb)),
            ("curb-red-yellow-w1", Some(Kerb)),
            ("tire-wall-e3", Some(Tires)),
            ("straw-wall-d2", Some(Straw)),
            ("barrier-wooden", Some(Wood)),
            ("m-wall", Some(Wall)),
            ("armco-wire", Some(Fence)),
            ("barrier2", Some(Fence)),
            ("ole-bushes-1", Some(Bushes)),
            ("landscape1", None),
        ];
        for (name, want) in cases {
            assert_eq!(classify_surface(name), want, "{name}");
        }
    }

    #[test]
    fn the_fixed_look_of_the_built_in_tracks_is_unchanged_by_surfaces() {
        // The built-in tracks name no surfaces: every step keeps the fixed rules.
        let track = Track::load("dirl-technical").unwrap();
        assert!(track.look.surfaces.is_empty() && !track.look.has_borders);
        let look = Appearance::torcs();
        let mesh = build(&track, &look);
        let shade = |c: Rgb| {
            let (vertices, indices, detail, detail_indices) = (vec![], vec![], vec![], vec![]);
            let b = Builder { look: &look, origin: [0.0; 3], vertices, indices, detail, detail_indices, to_detail: false, class: SurfaceClass::Road };
            b.shade(c, [0.0, 0.0, 1.0])
        };
        let has = |c: Rgb| mesh.vertices.iter().any(|v| v.color == shade(c));
        assert!(has(look.asphalt) && has(look.grass) && has(look.sand) && has(look.kerb_white) && has(look.line));
        assert!(!has(look.dirt) && !has(look.concrete));
    }

    #[test]
    fn randomized_looks_differ() {
        assert_ne!(Appearance::randomized(1), Appearance::randomized(2));
        assert_eq!(Appearance::randomized(3), Appearance::randomized(3));
    }
}
