//! Tracks: TORCS track files (and dirl's built-in tracks, written in the same format) turned
//! into a centre line with elevation, banking, sides and walls, plus the queries the
//! simulator needs every step: where a point is along and across the track, the distance to
//! the next curve, and the road edges for the range finders.

mod builtin;
pub mod geometry;
mod units;
pub mod xml;

use std::path::{Path, PathBuf};

pub use builtin::{BUILTIN_TRACKS, DEFAULT_TRACK};
use geometry::Geometry;

use crate::error::{Result, SimError};

/// Curves with a radius at least this large count as straight for `d1` (m).
pub const DEFAULT_CURVE_RADIUS_THRESHOLD: f64 = 500.0;
/// `d1` is capped at this distance (m).
pub const D1_CAP: f64 = 200.0;
/// Spacing of the station table used for projection and meshes (at most, m).
const STATION_SPACING: f64 = 1.0;
/// Height of a `wall` border whose segment gives it none (m): TORCS's loader reads 0 there
/// (a border's height does not carry over), dirl draws and builds such a wall this high.
pub const DEFAULT_WALL_BORDER_HEIGHT: f64 = 1.2;

/// The centre line at one distance from the start.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CenterPose {
    pub s: f64,
    pub x: f64,
    pub y: f64,
    pub z: f64,
    /// Direction of travel (rad, counter-clockwise from +x).
    pub heading: f64,
    /// Signed curvature (1/m, positive for a left curve).
    pub curvature: f64,
    /// Banking (rad, positive when the left edge is higher).
    pub bank: f64,
    /// Width of the run-off (TORCS's side) beyond each border (m).
    pub left_side: f64,
    pub right_side: f64,
    /// Width of the border between each road edge and its side (m, 0 where there is none).
    pub left_border: f64,
    pub right_border: f64,
    /// Height of the wall that a `wall` border puts at the road edge (m), `None` for any
    /// other border or none.
    pub left_border_wall: Option<f64>,
    pub right_border_wall: Option<f64>,
    /// Whether the barrier's style is `wall` or `fence` (or not given): only how it looks;
    /// every barrier stops cars, as in TORCS.
    pub left_wall: bool,
    pub right_wall: bool,
    /// Index of the TORCS segment.
    pub segment: usize,
}

/// Where a point lies relative to the track.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrackLocation {
    /// Distance from the start line along the centre line, in [0, length).
    pub s: f64,
    /// Signed distance from the centre line (m, positive to the left).
    pub lateral: f64,
    /// Heading of the track at `s` (rad).
    pub heading: f64,
    /// Height of the road surface under the point (m).
    pub z: f64,
    /// Index into the station table, a hint for the next query.
    pub station: usize,
}

/// A point of a road-edge polyline, for the range finders.
#[derive(Clone, Copy, Debug)]
struct EdgePoint {
    s: f64,
    left: [f64; 2],
    right: [f64; 2],
}

/// A border's `style`: flat (`plan`), a kerb (`curb`) or a low wall (`wall`, and any other
/// name, as in TORCS).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BorderStyle {
    Plan,
    Curb,
    Wall,
}

/// A barrier's `style`: `fence`, or a wall (any other name, as in TORCS).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BarrierStyle {
    Wall,
    Fence,
}

/// The border between the road edge and the side (run-off) of one segment.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Border {
    pub style: BorderStyle,
    /// Index into [`TrackLook::surfaces`]; `None` where the file names none.
    pub surface: Option<u16>,
    /// Width (m, > 0) and height (m).
    pub width: f32,
    pub height: f32,
}

impl Border {
    /// The height of the wall this border puts at the road edge (m): `Some` for a `wall`
    /// border (its own height, or [`DEFAULT_WALL_BORDER_HEIGHT`] where the file gives none).
    pub fn wall_height(self) -> Option<f64> {
        (self.style == BorderStyle::Wall)
            .then_some(if self.height > 0.0 { self.height as f64 } else { DEFAULT_WALL_BORDER_HEIGHT })
    }
}

/// How one side of a segment looks. Surfaces are indices into [`TrackLook::surfaces`];
/// `None` means the file names nothing, and the renderer keeps its own look there.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SideLook {
    /// The side's (run-off's) surface.
    pub surface: Option<u16>,
    /// `None` where the border's width is 0 (TORCS then builds none).
    pub border: Option<Border>,
    pub barrier_surface: Option<u16>,
    pub barrier_style: Option<BarrierStyle>,
    /// Barrier height (m).
    pub barrier_height: Option<f32>,
}

/// How one segment looks: its road surface and its two sides.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SegmentLook {
    pub road: Option<u16>,
    pub left: SideLook,
    pub right: SideLook,
}

/// The lighting and background of a track file's `Graphic` section. A colour (or the light's
/// position) is `None` where the file gives none of its components; a component it leaves out
/// takes TORCS's default (`Graphic::TORCS_*`, as TORCS's `grscene.cpp` and `track.cpp` read
/// them).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Graphic {
    /// `background color R/G/B`: TORCS's clear colour, around its background image, and (times
    /// 0.8) its fog colour.
    pub background: Option<[f32; 3]>,
    /// `ambient color R/G/B` and `diffuse color R/G/B`: the colours of TORCS's one light.
    pub ambient: Option<[f32; 3]>,
    pub diffuse: Option<[f32; 3]>,
    /// `light position x/y/z` (m, world frame): TORCS's light shines from there towards the
    /// track (a directional light).
    pub light_position: Option<[f64; 3]>,
}

impl Graphic {
    pub const TORCS_BACKGROUND: [f32; 3] = [0.0, 0.0, 0.1];
    pub const TORCS_AMBIENT: [f32; 3] = [0.2, 0.2, 0.2];
    pub const TORCS_DIFFUSE: [f32; 3] = [0.8, 0.8, 0.8];
    pub const TORCS_LIGHT_POSITION: [f64; 3] = [0.0, 0.0, 200.0];

    fn from_spec(g: &xml::GraphicSpec) -> Self {
        fn colour(c: &[Option<f64>; 3], default: [f32; 3]) -> Option<[f32; 3]> {
            c.iter().any(Option::is_some).then(|| [0, 1, 2].map(|i| c[i].map_or(default[i], |v| v as f32)))
        }
        let p = &g.light_position;
        Graphic {
            background: colour(&g.background, Self::TORCS_BACKGROUND),
            ambient: colour(&g.ambient, Self::TORCS_AMBIENT),
            diffuse: colour(&g.diffuse, Self::TORCS_DIFFUSE),
            light_position: p
                .iter()
                .any(Option::is_some)
                .then(|| [0, 1, 2].map(|i| p[i].unwrap_or(Self::TORCS_LIGHT_POSITION[i]))),
        }
    }
}

/// The surfaces, borders and barriers a track file names, per segment, resolved as TORCS's
/// loaders (`track4.cpp`, `track3.cpp`) do: the main track's values are the defaults of the
/// first segment, and a segment that omits a value keeps the previous segment's, except the
/// border height, which is 0 where a segment does not give it. The renderer reads all of
/// it; physics reads the borders (their widths, and the walls of `wall` borders), which
/// [`Track::pose_at`] puts into each [`CenterPose`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TrackLook {
    /// The distinct surface names, in order of first use.
    pub surfaces: Vec<String>,
    /// One per segment, as [`geometry::Geometry::segments`].
    pub segments: Vec<SegmentLook>,
    /// Whether the file gives any border (width > 0) anywhere: then kerbs go only where
    /// borders say `curb`.
    pub has_borders: bool,
    /// The file's `Graphic` section.
    pub graphic: Graphic,
}

impl TrackLook {
    fn from_spec(spec: &xml::TrackSpec) -> Self {
        let mut look = TrackLook { graphic: Graphic::from_spec(&spec.graphic), ..TrackLook::default() };
        /// The running values of one side.
        #[derive(Clone, Default)]
        struct Running {
            surface: Option<String>,
            border_surface: Option<String>,
            border_width: f64,
            border_style: Option<String>,
            barrier_surface: Option<String>,
            barrier_style: Option<String>,
            barrier_height: Option<f64>,
        }
        impl Running {
            /// Takes what `side` gives; keeps the rest. Returns the border height, which
            /// does not carry over.
            fn update(&mut self, side: &xml::SideLookSpec) -> f64 {
                let keep = |new: &Option<String>, old: &mut Option<String>| {
                    if new.is_some() {
                        old.clone_from(new);
                    }
                };
                keep(&side.surface, &mut self.surface);
                keep(&side.border_surface, &mut self.border_surface);
                keep(&side.border_style, &mut self.border_style);
                keep(&side.barrier_surface, &mut self.barrier_surface);
                keep(&side.barrier_style, &mut self.barrier_style);
                self.border_width = side.border_width.unwrap_or(self.border_width);
                self.barrier_height = side.barrier_height.or(self.barrier_height);
                side.border_height.unwrap_or(0.0)
            }
        }
        let mut road = None;
        let (mut left, mut right) = (Running::default(), Running::default());
        let side = |run: &Running, height: f64, surfaces: &mut Vec<String>| SideLook {
            surface: intern(&run.surface, surfaces),
            border: (run.border_width > 0.0).then(|| Border {
                style: match run.border_style.as_deref() {
                    None | Some("plan") => BorderStyle::Plan,
                    Some("curb") => BorderStyle::Curb,
                    Some(_) => BorderStyle::Wall,
                },
                surface: intern(&run.border_surface, surfaces),
                width: run.border_width as f32,
                height: height as f32,
            }),
            barrier_surface: intern(&run.barrier_surface, surfaces),
            barrier_style: run
                .barrier_style
                .as_deref()
                .map(|s| if s == "fence" { BarrierStyle::Fence } else { BarrierStyle::Wall }),
            barrier_height: run.barrier_height.map(|h| h as f32),
        };
        // The main track first (its values are the defaults), then each segment.
        for (k, seg) in std::iter::once(&spec.look).chain(spec.segments.iter().map(|s| &s.look)).enumerate() {
            if seg.surface.is_some() {
                road.clone_from(&seg.surface);
            }
            let (lh, rh) = (left.update(&seg.left), right.update(&seg.right));
            if k == 0 {
                continue;
            }
            let left_look = side(&left, lh, &mut look.surfaces);
            let right_look = side(&right, rh, &mut look.surfaces);
            let road = intern(&road, &mut look.surfaces);
            look.has_borders |= left_look.border.is_some() || right_look.border.is_some();
            look.segments.push(SegmentLook { road, left: left_look, right: right_look });
        }
        look
    }
}

/// The index of `name` in `surfaces`, added if new; `None` for no name (or past
/// `u16::MAX` names).
fn intern(name: &Option<String>, surfaces: &mut Vec<String>) -> Option<u16> {
    let name = name.as_deref()?;
    if let Some(i) = surfaces.iter().position(|s| s == name) {
        return Some(i as u16);
    }
    if surfaces.len() >= u16::MAX as usize {
        return None;
    }
    surfaces.push(name.to_string());
    Some((surfaces.len() - 1) as u16)
}

/// A loaded track.
#[derive(Clone, Debug)]
pub struct Track {
    pub name: String,
    /// Where it came from: a file path, or `builtin:<name>`.
    pub source: String,
    pub geometry: Geometry,
    stations: Vec<CenterPose>,
    station_ds: f64,
    edges: Vec<EdgePoint>,
    /// Per segment: whether it is a curve for d1, and the start of the next curve (m, may
    /// exceed the length: it wraps).
    segment_is_curve: Vec<bool>,
    next_curve_start: Vec<f64>,
    /// The surfaces its file names, per segment (for the renderer).
    pub look: TrackLook,
}

impl Track {
    /// Parses TORCS XML text. `source` names it in errors.
    pub fn from_xml(text: &str, source: &str) -> Result<Self> {
        let spec = xml::parse_track_xml(text, source)?;
        let geometry = geometry::build(&spec, source)?;
        let look = TrackLook::from_spec(&spec);
        Ok(Self::from_geometry(spec.name, source.to_string(), geometry, look, DEFAULT_CURVE_RADIUS_THRESHOLD))
    }

    /// Loads a built-in track by name, an installed TORCS track by name, or a file by path.
    pub fn load(name_or_path: &str) -> Result<Self> {
        if let Some(text) = builtin::builtin_xml(name_or_path) {
            return Self::from_xml(text, &format!("builtin:{name_or_path}"));
        }
        let path = Path::new(name_or_path);
        let looks_like_path = name_or_path.contains('/') || name_or_path.ends_with(".xml");
        if looks_like_path || path.exists() {
            return Self::load_file(path);
        }
        if let Some(p) = find_installed(name_or_path) {
            return Self::load_file(&p);
        }
        Err(SimError::track(
            name_or_path,
            format!(
                "unknown track name (not built in, not installed, not a file); known names: {}",
                list_tracks().join(", ")
            ),
        ))
    }

    /// Loads a TORCS track file.
    pub fn load_file(path: &Path) -> Result<Self> {
        let source = path.display().to_string();
        let meta = std::fs::metadata(path).map_err(|e| SimError::track(&source, format!("cannot read: {e}")))?;
        if meta.is_dir() {
            return Err(SimError::track(&source, "is a directory, not a track file"));
        }
        if meta.len() as usize > xml::MAX_FILE_BYTES {
            return Err(SimError::track(&source, format!("file is larger than {} MiB", xml::MAX_FILE_BYTES >> 20)));
        }
        let bytes = std::fs::read(path).map_err(|e| SimError::track(&source, format!("cannot read: {e}")))?;
        Self::from_bytes(&bytes, &source)
    }

    /// Parses the bytes of a TORCS track file (what [`Track::load_file`] does once it has
    /// read the file): any input gives a track or an error, never a panic (fuzzed, see
    /// `fuzz/`). `source` names it in errors.
    pub fn from_bytes(bytes: &[u8], source: &str) -> Result<Self> {
        if bytes.is_empty() {
            return Err(SimError::track(source, "file is empty"));
        }
        let text = std::str::from_utf8(bytes).map_err(|_| SimError::track(source, "not a text file (invalid UTF-8)"))?;
        Self::from_xml(text, source)
    }

    fn from_geometry(name: String, source: String, geometry: Geometry, look: TrackLook, curve_threshold: f64) -> Self {
        let n = ((geometry.length / STATION_SPACING).ceil() as usize).max(8);
        let station_ds = geometry.length / n as f64;
        let mut track = Track {
            name,
            source,
            geometry,
            stations: Vec::new(),
            station_ds,
            edges: Vec::new(),
            segment_is_curve: Vec::new(),
            next_curve_start: Vec::new(),
            look,
        };
        track.stations = (0..n).map(|i| track.pose_at(i as f64 * station_ds)).collect();
        track.set_curve_threshold(curve_threshold);
        track.edges = track.build_edges();
        track
    }

    /// Sets the radius below which a segment counts as a curve for `d1`.
    pub fn set_curve_threshold(&mut self, threshold: f64) {
        let segs = &self.geometry.segments;
        self.segment_is_curve = segs.iter().map(|s| s.turn != 0.0 && s.radius < threshold).collect();
        let n = segs.len();
        self.next_curve_start = vec![f64::INFINITY; n];
        // Walk backwards twice around the ring so every segment sees the next curve ahead.
        let mut next = f64::INFINITY;
        for k in (0..2 * n).rev() {
            let i = k % n;
            let lap = if k >= n { self.geometry.length } else { 0.0 };
            self.next_curve_start[i] = next;
            if self.segment_is_curve[i] {
                next = segs[i].s0 + lap;
            }
        }
    }

    pub fn length(&self) -> f64 {
        self.geometry.length
    }

    pub fn width(&self) -> f64 {
        self.geometry.width
    }

    pub fn closure_gap(&self) -> f64 {
        self.geometry.closure_gap
    }

    /// The station table: poses every `station_spacing()` metres from the start line.
    pub fn stations(&self) -> &[CenterPose] {
        &self.stations
    }

    pub fn station_spacing(&self) -> f64 {
        self.station_ds
    }

    /// The exact centre line at distance `s` (wrapped).
    pub fn pose_at(&self, s: f64) -> CenterPose {
        let g = &self.geometry;
        let s = s.rem_euclid(g.length);
        let pi = g.piece_index(s);
        let p = &g.pieces[pi];
        let u = (s - p.s0).clamp(0.0, p.length);
        let (x, y, heading) = p.at(u);
        let seg = &g.segments[p.segment];
        let useg = s - seg.s0;
        let (zl, zr) = seg.edge_heights(useg);
        let (ls, rs) = seg.side_widths(useg);
        let borders = self.look.segments.get(p.segment).copied().unwrap_or_default();
        let (lb, rb) = (borders.left.border, borders.right.border);
        CenterPose {
            s,
            x,
            y,
            z: 0.5 * (zl + zr),
            heading,
            curvature: p.curvature,
            bank: ((zl - zr) / g.width).atan(),
            left_side: ls,
            right_side: rs,
            left_border: lb.map_or(0.0, |b| b.width as f64),
            right_border: rb.map_or(0.0, |b| b.width as f64),
            left_border_wall: lb.and_then(Border::wall_height),
            right_border_wall: rb.and_then(Border::wall_height),
            left_wall: seg.left_wall,
            right_wall: seg.right_wall,
            segment: p.segment,
        }
    }

    /// Centre-line points (x, y, z) every `spacing` metres (at least 4 points; spacings
    /// below 1 cm, NaN included, count as 1 cm).
    pub fn centerline(&self, spacing: f64) -> Vec<[f64; 3]> {
        let n = ((self.length() / spacing.max(0.01)).ceil() as usize).max(4);
        let ds = self.length() / n as f64;
        (0..n)
            .map(|i| {
                let p = self.pose_at(i as f64 * ds);
                [p.x, p.y, p.z]
            })
            .collect()
    }

    /// Distance along the track from `s` to the start of the next curve: 0 inside a curve,
    /// capped at [`D1_CAP`].
    pub fn d1(&self, s: f64) -> f64 {
        let s = s.rem_euclid(self.length());
        let seg = self.geometry.pieces[self.geometry.piece_index(s)].segment;
        if self.segment_is_curve[seg] {
            return 0.0;
        }
        let mut d = self.next_curve_start[seg] - s;
        if d < 0.0 {
            d += self.length();
        }
        d.min(D1_CAP)
    }

    /// Where the point (x, y, z) is relative to the track. `hint` is the `station` of a
    /// recent location of the same car: the search walks from there, so it follows the car
    /// through crossings and is O(1) per step. Without a hint it searches every station.
    pub fn locate(&self, x: f64, y: f64, z: f64, hint: Option<usize>) -> TrackLocation {
        let n = self.stations.len();
        let mut i = match hint {
            Some(h) if h < n => h,
            _ => {
                let mut best = (f64::INFINITY, 0usize);
                for (k, st) in self.stations.iter().enumerate() {
                    let d = (st.x - x).powi(2) + (st.y - y).powi(2) + 4.0 * (st.z - z).powi(2);
                    if d < best.0 {
                        best = (d, k);
                    }
                }
                best.1
            }
        };
        // Walk to the station interval [i, i+1] whose normal lines bracket the point:
        // along_i = (q - p_i) . tangent_i is >= 0 at i and < 0 at i + 1. Unlike projecting
        // onto chords, this leaves no gaps or overlaps on either side of a curve.
        let along = |k: usize| {
            let st = &self.stations[k];
            (x - st.x) * st.heading.cos() + (y - st.y) * st.heading.sin()
        };
        let mut fa = along(i);
        let mut fb = along((i + 1) % n);
        for _ in 0..n {
            if fa < 0.0 {
                i = (i + n - 1) % n;
                fb = fa;
                fa = along(i);
            } else if fb >= 0.0 {
                i = (i + 1) % n;
                fa = fb;
                fb = along((i + 1) % n);
            } else {
                break;
            }
        }
        let t = if fa - fb > 0.0 { (fa / (fa - fb)).clamp(0.0, 1.0) } else { 0.0 };
        let mut s = ((i as f64 + t) * self.station_ds).rem_euclid(self.length());
        // Two Newton steps on the exact centre line make s exact within a piece.
        let mut p = self.pose_at(s);
        for _ in 0..2 {
            let (c, sn) = (p.heading.cos(), p.heading.sin());
            let lat = -(x - p.x) * sn + (y - p.y) * c;
            let step = ((x - p.x) * c + (y - p.y) * sn) / (1.0 - p.curvature * lat).max(0.1);
            s = (s + step.clamp(-self.station_ds, self.station_ds)).rem_euclid(self.length());
            p = self.pose_at(s);
        }
        let (c, sn) = (p.heading.cos(), p.heading.sin());
        let lateral = -(x - p.x) * sn + (y - p.y) * c;
        TrackLocation { s, lateral, heading: p.heading, z: p.z + lateral * p.bank.tan(), station: i }
    }

    fn build_edges(&self) -> Vec<EdgePoint> {
        let half = self.width() / 2.0;
        let edge = |p: &CenterPose| {
            let (nx, ny) = (-p.heading.sin(), p.heading.cos());
            EdgePoint { s: p.s, left: [p.x + nx * half, p.y + ny * half], right: [p.x - nx * half, p.y - ny * half] }
        };
        let mut out = vec![edge(&self.stations[0])];
        let mut last_heading = self.stations[0].heading;
        let mut last_s = 0.0;
        for st in &self.stations[1..] {
            // Keep a point every degree of turning, and at least every 50 m.
            if (st.heading - last_heading).abs() > 0.0175 || st.s - last_s > 50.0 {
                out.push(edge(st));
                last_heading = st.heading;
                last_s = st.s;
            }
        }
        out
    }

    /// Range finders: the distance from (x, y) to the road edges along each absolute
    /// direction in `directions` (rad), at most `max_range`. Rays that hit nothing read
    /// `max_range`. `s` is the point's distance along the track (from [`Track::locate`]).
    pub fn range_finders(&self, x: f64, y: f64, s: f64, directions: &[f64], max_range: f64, out: &mut [f64]) {
        debug_assert_eq!(directions.len(), out.len());
        out.iter_mut().for_each(|o| *o = max_range);
        let dirs: Vec<(f64, f64)> = directions.iter().map(|a| (a.cos(), a.sin())).collect();
        let len = self.length();
        let m = self.edges.len();
        // Start a little behind the car and walk ahead far enough for the longest ray.
        let back = max_range + self.width();
        let start_s = (s - back).rem_euclid(len);
        let mut k = match self.edges.binary_search_by(|e| e.s.partial_cmp(&start_s).unwrap()) {
            Ok(k) => k,
            Err(k) => k.saturating_sub(1),
        };
        let mut walked = 0.0;
        let span = back + 2.0 * max_range + self.width();
        let mut prev_s = self.edges[k].s;
        for _ in 0..m {
            let a = &self.edges[k];
            let b = &self.edges[(k + 1) % m];
            let mut ds = b.s - prev_s;
            if ds < 0.0 {
                ds += len;
            }
            walked += ds;
            prev_s = b.s;
            let worst = out.iter().cloned().fold(0.0f64, f64::max);
            for (p, q) in [(a.left, b.left), (a.right, b.right)] {
                if point_segment_distance(x, y, p, q) > worst {
                    continue;
                }
                let (ex, ey) = (q[0] - p[0], q[1] - p[1]);
                let (wx, wy) = (p[0] - x, p[1] - y);
                for (o, &(dx, dy)) in out.iter_mut().zip(&dirs) {
                    let denom = dx * ey - dy * ex;
                    if denom.abs() < 1e-12 {
                        continue;
                    }
                    let t = (wx * ey - wy * ex) / denom;
                    let u = (wx * dy - wy * dx) / denom;
                    if t >= 0.0 && (0.0..=1.0).contains(&u) && t < *o {
                        *o = t;
                    }
                }
            }
            if walked > span {
                break;
            }
            k = (k + 1) % m;
        }
    }
}

fn point_segment_distance(x: f64, y: f64, p: [f64; 2], q: [f64; 2]) -> f64 {
    let (ex, ey) = (q[0] - p[0], q[1] - p[1]);
    let l2 = ex * ex + ey * ey;
    let t = if l2 > 0.0 { (((x - p[0]) * ex + (y - p[1]) * ey) / l2).clamp(0.0, 1.0) } else { 0.0 };
    ((p[0] + t * ex - x).powi(2) + (p[1] + t * ey - y).powi(2)).sqrt()
}

/// Where installed TORCS tracks live (Debian's torcs-data), searched by name.
pub const TORCS_TRACK_DIRS: &[&str] = &["/usr/share/games/torcs/tracks", "/usr/local/share/games/torcs/tracks"];

fn installed_track_files() -> Vec<(String, PathBuf)> {
    let mut out = Vec::new();
    let extra = std::env::var("DIRL_TORCS_TRACKS").ok();
    let dirs = extra.iter().map(String::as_str).chain(TORCS_TRACK_DIRS.iter().copied());
    for root in dirs {
        let Ok(categories) = std::fs::read_dir(root) else { continue };
        for cat in categories.flatten() {
            let Ok(tracks) = std::fs::read_dir(cat.path()) else { continue };
            for t in tracks.flatten() {
                let name = t.file_name().to_string_lossy().to_string();
                let file = t.path().join(format!("{name}.xml"));
                if file.is_file() {
                    out.push((name, file));
                }
            }
        }
    }
    out.sort();
    out
}

fn find_installed(name: &str) -> Option<PathBuf> {
    installed_track_files().into_iter().find(|(n, _)| n == name).map(|(_, p)| p)
}

/// Names of the built-in tracks, then of installed TORCS tracks.
pub fn list_tracks() -> Vec<String> {
    let mut names: Vec<String> = BUILTIN_TRACKS.iter().map(|s| s.to_string()).collect();
    for (n, _) in installed_track_files() {
        if !names.contains(&n) {
            names.push(n);
        }
    }
    names
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A track of three 100 m straights: `main` inside the main track, `segs[i]` inside
    /// segment i.
    fn track(main: &str, segs: [&str; 3]) -> Track {
        let segs: String = segs
            .iter()
            .enumerate()
            .map(|(i, extra)| {
                format!(r#"<section name="s{i}"><attstr name="type" val="str"/><attnum name="lg" val="100"/>{extra}</section>"#)
            })
            .collect();
        let xml = format!(
            r#"<params name="t"><section name="Main Track"><attnum name="width" val="10"/>{main}
            <section name="Track Segments">{segs}</section></section></params>"#
        );
        Track::from_xml(&xml, "t.xml").unwrap()
    }

    fn name(t: &Track, i: Option<u16>) -> Option<&str> {
        i.map(|i| t.look.surfaces[i as usize].as_str())
    }

    #[test]
    fn surfaces_carry_over_from_the_main_track_and_the_previous_segment() {
        let t = track(
            r#"<attstr name="surface" val="dirt"/>
               <section name="Left Side"><attstr name="surface" val="grass"/></section>
               <section name="Left Border"><attstr name="style" val="curb"/><attnum name="width" val="1.5"/>
                 <attnum name="height" val="0.1"/></section>
               <section name="Right Barrier"><attstr name="style" val="fence"/><attstr name="surface" val="armco"/></section>"#,
            [
                "",
                r#"<attstr name="surface" val="asphalt"/><section name="Left Side"><attstr name="surface" val="sand"/></section>
                   <section name="Left Border"><attstr name="style" val="plan"/><attnum name="height" val="0.2"/></section>
                   <section name="Right Barrier"><attstr name="style" val="wall"/></section>"#,
                r#"<section name="Left Border"><attnum name="width" val="0"/></section>"#,
            ],
        );
        let s = &t.look.segments;
        assert_eq!(s.len(), 3);
        assert_eq!([name(&t, s[0].road), name(&t, s[1].road), name(&t, s[2].road)], [Some("dirt"), Some("asphalt"), Some("asphalt")]);
        let left: Vec<_> = s.iter().map(|g| name(&t, g.left.surface)).collect();
        assert_eq!(left, [Some("grass"), Some("sand"), Some("sand")]);
        assert_eq!(s[0].right.surface, None, "no side surface named anywhere");
        // Border style and width carry over; the height does not (TORCS: 0 unless given),
        // and a width of 0 means no border.
        let b0 = s[0].left.border.unwrap();
        let b1 = s[1].left.border.unwrap();
        assert_eq!((b0.style, b0.width, b0.height), (BorderStyle::Curb, 1.5, 0.0));
        assert_eq!((b1.style, b1.width, b1.height), (BorderStyle::Plan, 1.5, 0.2));
        assert_eq!(s[2].left.border, None);
        assert!(t.look.has_borders && s[0].right.border.is_none());
        assert_eq!(
            [s[0].right.barrier_style, s[1].right.barrier_style, s[2].right.barrier_style],
            [Some(BarrierStyle::Fence), Some(BarrierStyle::Wall), Some(BarrierStyle::Wall)]
        );
        assert_eq!(name(&t, s[2].right.barrier_surface), Some("armco"));
    }

    #[test]
    fn version_3_attributes_name_surfaces_too() {
        let t = track(
            r#"<attstr name="rside surface" val="dirt-b"/><attstr name="lside surface" val="asphalt-pits"/>"#,
            ["", r#"<attstr name="lside surface" val="sand"/><attnum name="lborder width" val="abc"/>"#, ""],
        );
        let s = &t.look.segments;
        assert_eq!(name(&t, s[0].right.surface), Some("dirt-b"));
        assert_eq!([name(&t, s[0].left.surface), name(&t, s[2].left.surface)], [Some("asphalt-pits"), Some("sand")]);
        assert!(!t.look.has_borders, "a border width that is not a number is ignored, not an error");
    }

    #[test]
    fn version_3_side_widths_carry_over_as_in_torcs() {
        // TORCS's version 3 reader: the main track's `lside width` is where the first segment's
        // side starts; a segment's `lside start width` defaults to where the previous one
        // ended, its `lside end width` to its start; a segment's `lside width` is not read.
        let t = track(
            r#"<attnum name="lside width" val="4"/><attnum name="rside width" val="3"/>"#,
            [
                "",
                r#"<attnum name="lside end width" val="10"/><attnum name="rside width" val="9"/>"#,
                r#"<attnum name="lside start width" val="2"/>"#,
            ],
        );
        let widths = |s: f64| {
            let p = t.pose_at(s);
            (p.left_side, p.right_side)
        };
        assert_eq!(widths(50.0), (4.0, 3.0));
        let (l, r) = widths(150.0);
        assert!((l - 7.0).abs() < 1e-9 && r == 3.0, "({l}, {r})");
        assert_eq!(widths(250.0), (2.0, 3.0));
        // The section form wins where a file has both.
        let t = track(r#"<attnum name="lside width" val="4"/><section name="Left Side"><attnum name="width" val="1"/></section>"#, ["", "", ""]);
        assert_eq!(t.pose_at(50.0).left_side, 1.0);
    }

    #[test]
    fn the_graphic_section_is_read_with_torcs_defaults_for_what_it_leaves_out() {
        let xml = |graphic: &str| {
            format!(
                r#"<params name="t"><section name="Graphic">{graphic}</section><section name="Main Track">
                <attnum name="width" val="10"/><section name="Track Segments">
                <section name="a"><attstr name="type" val="str"/><attnum name="lg" val="100"/></section>
                </section></section></params>"#
            )
        };
        let num = |name: &str, v: &str| format!(r#"<attnum name="{name}" val="{v}"/>"#);
        let g = Track::from_xml(
            &xml(&[
                num("background color R", "0.1"),
                num("background color G", "0.2"),
                num("background color B", "0.3"),
                num("ambient color R", "0.05"),
                num("diffuse color G", "0.5"),
                num("diffuse color B", "oops"),
                num("light position x", "-10000"),
                num("light position z", "7000"),
            ]
            .concat()),
            "g.xml",
        )
        .unwrap()
        .look
        .graphic;
        assert_eq!(g.background, Some([0.1, 0.2, 0.3]));
        assert_eq!(g.ambient, Some([0.05, 0.2, 0.2]), "the components not given are TORCS's defaults");
        assert_eq!(g.diffuse, Some([0.8, 0.5, 0.8]), "a value that is not a number counts as not given");
        assert_eq!(g.light_position, Some([-10000.0, 0.0, 7000.0]));
        let none = Track::from_xml(&xml(&num("background type", "4")), "g.xml").unwrap().look.graphic;
        assert_eq!(none, Graphic::default());
    }

    #[test]
    fn built_in_tracks_name_no_surfaces() {
        for name in BUILTIN_TRACKS {
            let t = Track::load(name).unwrap();
            assert!(t.look.surfaces.is_empty() && !t.look.has_borders, "{name}");
            assert_eq!(t.look.graphic, Graphic::default(), "{name} has no Graphic section");
            assert_eq!(t.look.segments.len(), t.geometry.segments.len());
        }
    }
}
