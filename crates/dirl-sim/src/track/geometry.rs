//! Building a track's geometry from its [`TrackSpec`] the way TORCS's track loader does.
//!
//! Each segment is cut into steps: `profil steps`, or where that is 1 or absent,
//! `int(length / profil steps length) + 1` (the segment's own step length or the main
//! track's). A curve's length is `(radius + end radius) / 2 * arc`. A spiral (`end radius` !=
//! `radius`) is made of equal-length steps whose radius changes linearly from `radius` to
//! `end radius` (step k has radius `radius + k * (end radius - radius) / (steps - 1)`), the
//! common step length scaled so that the steps turn exactly `arc`. Each step is a straight
//! line or an exact circular arc: a [`Piece`].
//!
//! Elevation follows TORCS too: each segment has left and right edge heights at its start and
//! end (from `z start`/`z end`, their `left`/`right` forms, `grade`, and the banking angles;
//! a `grade` holds for the segments after it until another is given, as TORCS's loader reads
//! it with the last value as default), joined by a cubic Hermite spline whose end tangents
//! default to zero (`profil spline`) or a straight line (`profil linear`).

use super::xml::{MAX_HEIGHT, Profil, SegmentShape, SideSpec, TrackSpec};
use crate::error::{Result, SimError};

/// Most steps a whole track may have (bounds memory for hostile files).
pub const MAX_STEPS: usize = 1_000_000;
/// Longest track accepted (m). The longest real circuits are about 21 km; the station table
/// has a pose every metre, so this bounds its memory (and that of meshes built from it).
pub const MAX_TRACK_LENGTH: f64 = 100_000.0;

/// One step of the centre line: a straight line or a circular arc of constant curvature.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Piece {
    /// Distance from the start line at the beginning of the piece (m).
    pub s0: f64,
    pub length: f64,
    pub x0: f64,
    pub y0: f64,
    /// Heading of the centre line at the start (rad, counter-clockwise from +x).
    pub heading0: f64,
    /// Signed curvature (1/m, positive turning left); 0 on straights.
    pub curvature: f64,
    /// Index of the TORCS segment this step belongs to.
    pub segment: usize,
}

impl Piece {
    /// Position (x, y) and heading at distance `u` into the piece.
    pub fn at(&self, u: f64) -> (f64, f64, f64) {
        let k = self.curvature;
        let h = self.heading0 + k * u;
        if k.abs() < 1e-12 {
            (self.x0 + u * self.heading0.cos(), self.y0 + u * self.heading0.sin(), h)
        } else {
            (
                self.x0 + (h.sin() - self.heading0.sin()) / k,
                self.y0 - (h.cos() - self.heading0.cos()) / k,
                h,
            )
        }
    }
}

/// Per-segment data: elevation spline, side widths, barriers, and whether it is a curve.
#[derive(Clone, Debug, PartialEq)]
pub struct Segment {
    pub name: String,
    pub s0: f64,
    pub length: f64,
    /// Radius of the curve (the smaller of start and end radius), `f64::INFINITY` on straights.
    pub radius: f64,
    /// +1 left curve, -1 right curve, 0 straight.
    pub turn: f64,
    /// Heights of the left and right road edges at start and end (m).
    pub z_left: [f64; 2],
    pub z_right: [f64; 2],
    /// Hermite tangents (dz per unit of the segment's parameter t in [0, 1]).
    pub tangent_left: [f64; 2],
    pub tangent_right: [f64; 2],
    /// Width of the left and right sides (the run-off beyond the road edge) at start and end.
    pub left_side: [f64; 2],
    pub right_side: [f64; 2],
    /// Whether the segment has a wall (TORCS `style` wall or fence) on that side.
    pub left_wall: bool,
    pub right_wall: bool,
}

fn hermite(p0: f64, p1: f64, t0: f64, t1: f64, t: f64) -> f64 {
    let t2 = t * t;
    let t3 = t2 * t;
    (2.0 * t3 - 3.0 * t2 + 1.0) * p0 + (-2.0 * t3 + 3.0 * t2) * p1 + (t3 - 2.0 * t2 + t) * t0 + (t3 - t2) * t1
}

impl Segment {
    /// Heights of the left and right road edges at distance `u` into the segment.
    pub fn edge_heights(&self, u: f64) -> (f64, f64) {
        let t = if self.length > 0.0 { (u / self.length).clamp(0.0, 1.0) } else { 0.0 };
        (
            hermite(self.z_left[0], self.z_left[1], self.tangent_left[0], self.tangent_left[1], t),
            hermite(self.z_right[0], self.z_right[1], self.tangent_right[0], self.tangent_right[1], t),
        )
    }

    /// Side widths (left, right) at distance `u` into the segment, linear between its ends.
    pub fn side_widths(&self, u: f64) -> (f64, f64) {
        let t = if self.length > 0.0 { (u / self.length).clamp(0.0, 1.0) } else { 0.0 };
        (
            self.left_side[0] + t * (self.left_side[1] - self.left_side[0]),
            self.right_side[0] + t * (self.right_side[1] - self.right_side[0]),
        )
    }
}

/// The geometry of a whole track.
#[derive(Clone, Debug)]
pub struct Geometry {
    pub pieces: Vec<Piece>,
    pub segments: Vec<Segment>,
    pub length: f64,
    pub width: f64,
    /// Distance between where the last step ends and where the first begins (m, 3-D).
    pub closure_gap: f64,
}

/// A segment's side widths at its start and end, as TORCS's loaders resolve them: `start
/// width`, else where the previous segment's side ended; `end width`, else `width`, else the
/// start width. So a segment that gives only `width` widens (or narrows) its side linearly
/// from the previous end to `width`.
fn resolve_side(spec: &SideSpec, prev_end: f64) -> [f64; 2] {
    let start = spec.start_width.unwrap_or(prev_end);
    let end = spec.end_width.or(spec.width).unwrap_or(start);
    [start, end]
}

fn is_wall(style: &Option<String>, inherited: bool) -> bool {
    match style.as_deref() {
        Some("wall") | Some("fence") => true,
        Some(_) => false,
        None => inherited,
    }
}

/// Builds the geometry; `source` names the file in errors.
pub fn build(spec: &TrackSpec, source: &str) -> Result<Geometry> {
    let width = spec.width;
    let global_step = spec.profil_steps_length;
    let mut pieces = Vec::new();
    let mut segments = Vec::with_capacity(spec.segments.len());

    // Running state, as in TORCS's loader.
    let (mut x, mut y, mut heading) = (0.0f64, 0.0f64, 0.0f64);
    let mut s_total = 0.0f64;
    let (mut zel, mut zer) = (0.0f64, 0.0f64);
    let (mut etgtl, mut etgtr) = (0.0f64, 0.0f64);
    // Main-track sides: TORCS reads only their `width` (default 0), where the first segment's
    // sides start; walls where the main track has them.
    let mut left_end = spec.left_side.width.unwrap_or(0.0);
    let mut right_end = spec.right_side.width.unwrap_or(0.0);
    let main_left_wall = is_wall(&spec.left_barrier, true);
    let main_right_wall = is_wall(&spec.right_barrier, true);
    let (mut left_wall, mut right_wall) = (main_left_wall, main_right_wall);
    // TORCS keeps the last `grade` given: a segment without one (and without `z end`) climbs
    // or falls at the grade of the last segment that had one.
    let mut grade: Option<f64> = None;

    for (index, seg) in spec.segments.iter().enumerate() {
        let err = |m: String| SimError::track(source, format!("segment {index} \"{}\": {m}", seg.name));
        let (length, radius, end_radius, arc, turn) = match seg.shape {
            SegmentShape::Straight { length } => (length, 0.0, 0.0, 0.0, 0.0),
            SegmentShape::Curve { turn, radius, end_radius, arc } => {
                ((radius + end_radius) / 2.0 * arc, radius, end_radius, arc, turn)
            }
        };

        // Elevation and banking at the segment's ends.
        let mut zsl = seg.z_start_left.unwrap_or(zel);
        let mut zsr = seg.z_start_right.unwrap_or(zer);
        let mut zel_s = seg.z_end_left.unwrap_or(zel);
        let mut zer_s = seg.z_end_right.unwrap_or(zer);
        grade = seg.grade.or(grade);
        let zs = match seg.z_start {
            Some(z) => {
                zsl = z;
                zsr = z;
                z
            }
            None => (zsl + zsr) / 2.0,
        };
        let ze = if let Some(z) = seg.z_end {
            zel_s = z;
            zer_s = z;
            z
        } else if let Some(g) = grade {
            zs + length * g
        } else {
            (zel_s + zer_s) / 2.0
        };
        let bank_s = seg.banking_start.unwrap_or(((zsl - zsr) / width).atan());
        let bank_e = seg.banking_end.unwrap_or(((zel_s - zer_s) / width).atan());
        let dz_s = bank_s.tan() * width / 2.0;
        let dz_e = bank_e.tan() * width / 2.0;
        let (zsl, zsr) = (zs + dz_s, zs - dz_s);
        let (zel_n, zer_n) = (ze + dz_e, ze - dz_e);
        // Heights given are within +-MAX_HEIGHT; grades and banking may add to them, up to a
        // point (beyond it, sums of huge values would lose all precision or overflow).
        let highest = [zsl, zsr, zel_n, zer_n].iter().fold(0.0f64, |m, z| if z.is_nan() { f64::NAN } else { m.max(z.abs()) });
        if highest.is_nan() || highest > 2.0 * MAX_HEIGHT {
            return Err(err(format!("the road edges reach a height of {highest:?} m (more than {} m)", 2.0 * MAX_HEIGHT)));
        }

        // Steps and tangents.
        let mut steps: usize = 1;
        let (stgtl, stgtr, etl, etr);
        match seg.profil {
            Profil::Spline => {
                let n = seg.profil_steps.unwrap_or(1.0) as usize;
                steps = n.max(1);
                if steps == 1 {
                    let lg = seg.profil_steps_length.unwrap_or(global_step);
                    if lg > 0.0 {
                        let n = (length / lg).floor() + 1.0;
                        if n > MAX_STEPS as f64 {
                            return Err(err(format!("{n:?} steps is more than {MAX_STEPS}")));
                        }
                        steps = n as usize;
                    }
                }
                let (mut sl, mut sr) = (seg.tangent_start_left.unwrap_or(etgtl), seg.tangent_start_right.unwrap_or(etgtr));
                let (mut el, mut er) = (seg.tangent_end_left.unwrap_or(etgtl), seg.tangent_end_right.unwrap_or(etgtr));
                if let Some(t) = seg.tangent_start {
                    sl = t;
                    sr = t;
                }
                if let Some(t) = seg.tangent_end {
                    el = t;
                    er = t;
                }
                stgtl = sl;
                stgtr = sr;
                etl = el;
                etr = er;
            }
            Profil::Linear => {
                stgtl = (zel_n - zsl) / length;
                etl = stgtl;
                stgtr = (zer_n - zsr) / length;
                etr = stgtr;
            }
        }
        if pieces.len() + steps > MAX_STEPS {
            return Err(err(format!("the track has more than {MAX_STEPS} steps")));
        }
        etgtl = etl;
        etgtr = etr;

        let ls = resolve_side(&seg.left_side, left_end);
        let rs = resolve_side(&seg.right_side, right_end);
        left_end = ls[1];
        right_end = rs[1];
        left_wall = is_wall(&seg.left_barrier, left_wall);
        right_wall = is_wall(&seg.right_barrier, right_wall);

        let seg_s0 = s_total;
        // Step lengths and radii (TORCS: equal-length steps; spirals scaled to turn `arc`).
        let mut cur_length = length / steps as f64;
        let mut dradius = 0.0;
        if turn != 0.0 && end_radius != radius {
            dradius = (end_radius - radius) / steps as f64;
            if steps != 1 {
                dradius = (end_radius - radius) / (steps - 1) as f64;
                let mut angle = 0.0;
                let mut r = radius;
                for _ in 0..steps {
                    angle += cur_length / r;
                    r += dradius;
                }
                cur_length *= arc / angle;
            }
        }
        let mut r = radius;
        for _ in 0..steps {
            let curvature = if turn == 0.0 {
                0.0
            } else if dradius != 0.0 {
                turn / r
            } else {
                // Constant radius: each step turns arc / steps exactly.
                turn * (arc / steps as f64) / cur_length
            };
            if turn != 0.0 && (r.is_nan() || r <= 0.0) {
                return Err(err(format!("spiral radius reaches {r:?} m")));
            }
            let p = Piece { s0: s_total, length: cur_length, x0: x, y0: y, heading0: heading, curvature, segment: index };
            let (nx, ny, nh) = p.at(cur_length);
            x = nx;
            y = ny;
            heading = nh;
            s_total += cur_length;
            pieces.push(p);
            if turn != 0.0 {
                r += dradius;
            }
        }
        let seg_length = s_total - seg_s0;
        if s_total.is_nan() || s_total > MAX_TRACK_LENGTH {
            return Err(err(format!("the track is longer than {} km here ({s_total:?} m)", MAX_TRACK_LENGTH / 1000.0)));
        }
        // Hermite tangents are given per metre in TORCS (T = tangent * length).
        segments.push(Segment {
            name: seg.name.clone(),
            s0: seg_s0,
            length: seg_length,
            radius: if turn == 0.0 { f64::INFINITY } else { radius.min(end_radius) },
            turn,
            z_left: [zsl, zel_n],
            z_right: [zsr, zer_n],
            tangent_left: [stgtl * length, etl * length],
            tangent_right: [stgtr * length, etr * length],
            left_side: ls,
            right_side: rs,
            left_wall,
            right_wall,
        });
        zel = zel_n;
        zer = zer_n;
    }
    let z_first = (segments[0].z_left[0] + segments[0].z_right[0]) / 2.0;
    let z_last = (zel + zer) / 2.0;
    let closure_gap = (x * x + y * y + (z_last - z_first).powi(2)).sqrt();
    if !s_total.is_finite() || s_total <= 0.0 {
        return Err(SimError::track(source, "the track has no length"));
    }
    Ok(Geometry { pieces, segments, length: s_total, width, closure_gap })
}

impl Geometry {
    /// Index of the piece that holds distance `s` (wrapped into [0, length)).
    pub fn piece_index(&self, s: f64) -> usize {
        let s = s.rem_euclid(self.length);
        match self.pieces.binary_search_by(|p| p.s0.partial_cmp(&s).unwrap_or(std::cmp::Ordering::Less)) {
            Ok(i) => i,
            Err(i) => i.saturating_sub(1),
        }
    }
}
