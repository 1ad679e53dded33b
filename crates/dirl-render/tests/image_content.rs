//! What the images show, measured: which side the kerb is on, where the road and the horizon
//! go when the camera yaws, shifts sideways, pitches or rolls, what is under the car off the
//! road, and that culling leaves every image as a draw without it.
//!
//! Pixels are classified by colour in the fixed appearance (`appearance_seed: None`):
//! asphalt grey, white (edge lines, kerb bands), kerb red, grass green, sand, sky blue. The
//! statistics are robust ones (medians over columns, means over rows, least-squares fits), and
//! each is compared with what a pinhole camera predicts: a point at angle `a` right of the
//! view axis lands `f tan(a)` pixels right of the image centre, `f = (W/2) / tan(hfov/2)`
//! (50.2 px at 64 px and 65 degrees). Each test fails for a camera mirrored left to right,
//! aimed off its axis, or with the sign of its yaw, pitch or roll flipped.
//!
//! Without any adapter these tests fail with the reason when `CI=true`, and print
//! `SKIP: ...` and pass otherwise.

mod common;

use common::{curve_track, render, renderer, shared_track, straight_track};
use dirl_render::{Camera, RenderConfig};
use dirl_sim::Track;

const W: usize = 64;
const H: usize = 64;
const PLANE: usize = W * H;
/// Eye height above the road (m), as the simulator's camera.
const EYE: f64 = 1.1;
/// The first row below the image centre (the horizon of a level camera lies between rows 31
/// and 32).
const MID: usize = H / 2;

/// Focal length of the default camera in pixels: `(W/2) / tan(hfov/2)`.
fn focal_px() -> f64 {
    (W as f64 / 2.0) / (RenderConfig::default().hfov_deg as f64 / 2.0).to_radians().tan()
}

/// What a pixel shows, from its colour in the fixed appearance.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Class {
    /// Asphalt grey (lit: 92, 92, 98; a little fog allowed). The walls, the other grey, are
    /// never bluer than red.
    Asphalt,
    /// Edge lines and the white kerb bands.
    White,
    KerbRed,
    Grass,
    Sand,
    Sky,
    Other,
}

fn classify(r: u8, g: u8, b: u8) -> Class {
    let (r, g, b) = (r as i32, g as i32, b as i32);
    if (75..=125).contains(&r) && (-2..=6).contains(&(g - r)) && (2..=16).contains(&(b - r)) {
        Class::Asphalt
    } else if r >= 200 && g >= 200 && b >= 200 {
        Class::White
    } else if r >= 150 && g <= 80 && b <= 80 {
        Class::KerbRed
    } else if g >= 100 && g >= r + 35 && g >= b + 50 {
        Class::Grass
    } else if r >= 160 && g >= 140 && r > g && r >= b + 50 {
        Class::Sand
    } else if r >= 55 && g > r && b >= r + 44 {
        Class::Sky
    } else {
        Class::Other
    }
}

/// One channel-first 64 x 64 image, classified.
struct Seen<'a>(&'a [u8]);

impl Seen<'_> {
    fn at(&self, x: usize, y: usize) -> Class {
        let p = y * W + x;
        classify(self.0[p], self.0[PLANE + p], self.0[2 * PLANE + p])
    }

    fn is_road(&self, x: usize, y: usize) -> bool {
        matches!(self.at(x, y), Class::Asphalt | Class::White)
    }

    /// Pixels of `class` in columns `xs` and rows `ys`.
    fn count(&self, class: Class, xs: std::ops::Range<usize>, ys: std::ops::Range<usize>) -> usize {
        ys.flat_map(|y| xs.clone().map(move |x| (x, y))).filter(|&(x, y)| self.at(x, y) == class).count()
    }

    /// Mean column (pixel centres, the image centre at 32.0) of the road pixels in rows `ys`.
    fn road_centroid(&self, ys: std::ops::Range<usize>) -> f64 {
        let xs: Vec<usize> = ys.flat_map(|y| (0..W).filter(move |&x| self.is_road(x, y))).collect();
        assert!(!xs.is_empty(), "no road pixels");
        xs.iter().map(|&x| x as f64 + 0.5).sum::<f64>() / xs.len() as f64
    }

    /// The road's middle in the far rows, where it lies wholly inside the image: per row
    /// `y` of 33..=37 (10 to 37 m ahead) whose road pixels neither touch a side, the middle
    /// of its first and last road pixel, relative to the image centre, with
    /// `t = y + 0.5 - 32` (rows below the centre). A straight road seen from `lateral` metres
    /// left of its centre line by a camera yawed `yaw` left has its middle at
    /// `f tan(yaw) + t lateral / EYE`.
    fn road_middles(&self) -> Vec<(f64, f64)> {
        let mut out = Vec::new();
        for y in MID + 1..=MID + 5 {
            let road: Vec<usize> = (0..W).filter(|&x| self.is_road(x, y)).collect();
            let (Some(&first), Some(&last)) = (road.first(), road.last()) else { continue };
            if first > 0 && last < W - 1 {
                let t = y as f64 + 0.5 - MID as f64;
                out.push((t, (first + last + 1) as f64 / 2.0 - MID as f64));
            }
        }
        assert!(out.len() >= 3, "the road lies wholly inside the image in only {} of rows 33..=37", out.len());
        out
    }

    /// The first row from the top in column `x` that is not sky.
    fn sky_ends(&self, x: usize) -> usize {
        (0..H).find(|&y| self.at(x, y) != Class::Sky).unwrap_or(H)
    }

    /// The horizon of columns `xs`: the median of [`sky_ends`](Self::sky_ends) (trees and
    /// boards poke above it in a few columns).
    fn horizon(&self, xs: std::ops::Range<usize>) -> f64 {
        let mut rows: Vec<usize> = xs.map(|x| self.sky_ends(x)).collect();
        rows.sort_unstable();
        let n = rows.len();
        if n % 2 == 1 { rows[n / 2] as f64 } else { (rows[n / 2 - 1] + rows[n / 2]) as f64 / 2.0 }
    }
}

fn images(out: &[u8]) -> impl Iterator<Item = Seen<'_>> {
    out.chunks_exact(3 * PLANE).map(Seen)
}

/// Least-squares line through `(x, y)` points: (intercept, slope).
fn fit(points: &[(f64, f64)]) -> (f64, f64) {
    let n = points.len() as f64;
    let (mx, my) = (points.iter().map(|p| p.0).sum::<f64>() / n, points.iter().map(|p| p.1).sum::<f64>() / n);
    let sxx: f64 = points.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = points.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let slope = sxy / sxx;
    (my - slope * mx, slope)
}

fn strictly_increasing(v: &[f64]) -> bool {
    v.windows(2).all(|w| w[1] > w[0])
}

/// A level camera at `s` on the centre line of `track`, yawed `yaw_deg` left of the track's
/// direction and pitched `pitch_deg` nose up, rolled `roll_deg` left side up.
fn posed(track: &Track, s: f64, yaw_deg: f64, pitch_deg: f64, roll_deg: f64) -> Camera {
    let base = Camera::on_track(track, s, 0.0, EYE);
    let heading = track.pose_at(s).heading;
    Camera::from_euler(base.position, heading + yaw_deg.to_radians(), pitch_deg.to_radians(), roll_deg.to_radians())
}

#[test]
fn in_a_left_curve_the_inside_kerb_is_on_the_left() {
    // Kerbs (red and white blocks) lie only on the inside of curves: the left of the image in
    // a left curve, the right in a right curve. The road ahead bends the same way.
    for (dir, inside_left) in [("lft", true), ("rgt", false)] {
        let track = curve_track(dir);
        // 20 and 10 m before the curve on the centre line; 10 and 25 m into it 3 m towards
        // the inside (from the centre line a 40 m curve's inside kerb stays out of the view).
        let inward = if inside_left { 3.0 } else { -3.0 };
        let places = [(80.0, 0.0), (90.0, 0.0), (110.0, inward), (125.0, inward)];
        let Some(mut r) = renderer(&track, places.len(), RenderConfig::default()) else { return };
        let cams: Vec<Camera> = places.iter().map(|&(s, l)| Camera::on_track(&track, s, l, EYE)).collect();
        let out = render(&mut r, &cams);
        for (img, (s, _)) in images(&out).zip(places) {
            let left = img.count(Class::KerbRed, 0..W / 2, MID..H);
            let right = img.count(Class::KerbRed, W / 2..W, MID..H);
            let (inside, outside) = if inside_left { (left, right) } else { (right, left) };
            println!("{dir} s={s}: kerb-red pixels left {left}, right {right}");
            assert!(inside >= 4, "{dir} curve, s={s}: only {inside} red kerb pixels on the inside half ({left} left, {right} right)");
            assert!(outside == 0, "{dir} curve, s={s}: {outside} red kerb pixels on the outside half ({left} left, {right} right)");
        }
        // Before the curve: the road's far rows lie on the curve's side.
        let before = images(&out).nth(1).unwrap().road_centroid(MID..MID + 3);
        println!("{dir} s=90: road centroid of rows 32..35 at {before:.2} (centre 32)");
        if inside_left {
            assert!(before < 28.0, "left curve ahead, but the far road is at column {before:.2}");
        } else {
            assert!(before > 36.0, "right curve ahead, but the far road is at column {before:.2}");
        }
    }
}

#[test]
fn yawing_moves_the_road_the_other_way_in_proportion() {
    // A camera yawed left by `yaw` sees the straight road's middle `f tan(yaw)` pixels right
    // of the centre, in every row; the road's slant does not change.
    let track = straight_track();
    let yaws = [-6.0, -4.0, -2.0, 0.0, 2.0, 4.0, 6.0];
    let Some(mut r) = renderer(&track, yaws.len(), RenderConfig::default()) else { return };
    let cams: Vec<Camera> = yaws.iter().map(|&y| posed(&track, 100.0, y, 0.0, 0.0)).collect();
    let out = render(&mut r, &cams);
    let f = focal_px();
    let (mut shifts, mut centroids) = (Vec::new(), Vec::new());
    for (img, &yaw) in images(&out).zip(&yaws) {
        let middles = img.road_middles();
        let shift = middles.iter().map(|m| m.1).sum::<f64>() / middles.len() as f64;
        let (_, slant) = fit(&middles);
        let centroid = img.road_centroid(MID..H);
        let expected = f * yaw.to_radians().tan();
        println!("yaw {yaw:+} deg: road middle {shift:+.2} px (pinhole {expected:+.2}), slant {slant:+.3} px/row, lower-half centroid {centroid:.2}");
        assert!((shift - expected).abs() <= 0.6, "yaw {yaw}: the road's middle is {shift:+.2} px off centre, a pinhole puts it at {expected:+.2}");
        assert!(slant.abs() <= 0.3, "yaw {yaw}: the straight road slants {slant:+.3} px a row seen from its centre line");
        shifts.push(shift);
        centroids.push(centroid);
    }
    assert!(strictly_increasing(&shifts), "the road's middle does not move right monotonically as the camera yaws left: {shifts:?}");
    assert!(strictly_increasing(&centroids), "the lower half's road centroid does not move right monotonically as the camera yaws left: {centroids:?}");
    let points: Vec<(f64, f64)> = yaws.iter().copied().zip(shifts.iter().copied()).collect();
    let (_, per_degree) = fit(&points);
    let expected = f * 1f64.to_radians();
    println!("{per_degree:.3} px per degree of yaw (pinhole, small angles: {expected:.3})");
    assert!((per_degree / expected - 1.0).abs() < 0.1, "{per_degree:.3} px per degree of yaw, a pinhole gives {expected:.3}");
}

#[test]
fn a_lateral_offset_towards_the_left_edge_moves_the_road_right() {
    // From `lateral` metres left of the centre line the straight road's middle lies
    // `t lateral / EYE` pixels right of the centre `t` rows below the horizon: it slants to
    // the right, through the image centre.
    let track = straight_track();
    let laterals = [-2.0, -1.0, 0.0, 1.0, 2.0];
    let Some(mut r) = renderer(&track, laterals.len(), RenderConfig::default()) else { return };
    let cams: Vec<Camera> = laterals.iter().map(|&l| Camera::on_track(&track, 100.0, l, EYE)).collect();
    let out = render(&mut r, &cams);
    let (mut slants, mut centroids) = (Vec::new(), Vec::new());
    for (img, &lateral) in images(&out).zip(&laterals) {
        let (at_horizon, slant) = fit(&img.road_middles());
        let centroid = img.road_centroid(MID..H);
        let expected = lateral / EYE;
        println!("lateral {lateral:+} m: road middle {at_horizon:+.2} px at the horizon, slant {slant:+.3} px/row (pinhole {expected:+.3}), lower-half centroid {centroid:.2}");
        assert!((slant - expected).abs() <= 0.2, "lateral {lateral}: the road slants {slant:+.3} px a row, a pinhole gives {expected:+.3}");
        assert!(at_horizon.abs() <= 1.0, "lateral {lateral}: the road's middle meets the horizon {at_horizon:+.2} px off centre");
        if lateral > 0.0 {
            assert!(centroid > 32.0, "{lateral} m left of the centre, the road's centroid is at column {centroid:.2} (centre 32)");
        } else if lateral < 0.0 {
            assert!(centroid < 32.0, "{} m right of the centre, the road's centroid is at column {centroid:.2} (centre 32)", -lateral);
        }
        slants.push(slant);
        centroids.push(centroid);
    }
    assert!(strictly_increasing(&slants), "the road's slant does not grow monotonically with the offset to the left: {slants:?}");
    assert!(strictly_increasing(&centroids), "the road's centroid does not move right monotonically with the offset to the left: {centroids:?}");
}

#[test]
fn off_the_road_the_bottom_rows_show_the_run_off() {
    // The bottom 12 rows see the ground 1.7 to 2.7 m ahead, +-1.7 m to the sides: asphalt on
    // the centre line, grass (sand on the outside of a tight curve) 8.5 m off it, with the
    // road beside, on the side it is.
    let bottom = H - 12..H;
    let share = |img: &Seen, class: Class| img.count(class, 0..W, bottom.clone()) as f64 / (W * bottom.len()) as f64;

    let straight = straight_track();
    let Some(mut r) = renderer(&straight, 3, RenderConfig::default()) else { return };
    let laterals = [0.0, 8.5, -8.5];
    let cams: Vec<Camera> = laterals.iter().map(|&l| Camera::on_track(&straight, 100.0, l, EYE)).collect();
    let out = render(&mut r, &cams);
    let seen: Vec<Seen> = images(&out).collect();
    let road = share(&seen[0], Class::Asphalt);
    println!("on the centre line: {:.1} % of the bottom rows asphalt", 100.0 * road);
    assert!(road >= 0.95, "on the centre line only {:.1} % of the bottom rows are asphalt", 100.0 * road);
    for (img, lateral) in seen[1..].iter().zip(&laterals[1..]) {
        let grass = share(img, Class::Grass);
        let centroid = img.road_centroid(MID..H);
        println!("{lateral:+} m: {:.1} % of the bottom rows grass, road centroid at column {centroid:.2}", 100.0 * grass);
        assert!(grass >= 0.95, "{lateral:+} m off the centre line only {:.1} % of the bottom rows are grass", 100.0 * grass);
        assert!(img.count(Class::Asphalt, 0..W, bottom.clone()) == 0, "{lateral:+} m off the centre line, asphalt under the car");
        if *lateral > 0.0 {
            assert!(centroid > 44.0, "on the left run-off, the road should be on the right; its centroid is at column {centroid:.2}");
        } else {
            assert!(centroid < 20.0, "on the right run-off, the road should be on the left; its centroid is at column {centroid:.2}");
        }
    }

    // Sand on the outside of the 40 m curves: the right of a left curve, the left of a right one.
    for (dir, lateral) in [("lft", -8.5), ("rgt", 8.5)] {
        let track = curve_track(dir);
        let mut r = renderer(&track, 2, RenderConfig::default()).unwrap();
        let out = render(&mut r, &[Camera::on_track(&track, 115.0, lateral, EYE), Camera::on_track(&track, 115.0, -lateral, EYE)]);
        let seen: Vec<Seen> = images(&out).collect();
        let (sand, inside_sand) = (share(&seen[0], Class::Sand), share(&seen[1], Class::Sand));
        println!("{dir} curve, {lateral:+} m: {:.1} % of the bottom rows sand ({:.1} % on the inside)", 100.0 * sand, 100.0 * inside_sand);
        assert!(sand >= 0.95, "{dir} curve, {lateral:+} m (outside): only {:.1} % of the bottom rows are sand", 100.0 * sand);
        assert!(inside_sand == 0.0, "{dir} curve, {:+} m (inside): sand under the car", -lateral);
    }
}

#[test]
fn the_horizon_moves_with_pitch_and_tilts_with_roll() {
    // Level, the horizon lies between rows 31 and 32; pitched `p` nose up it moves
    // `f tan(p)` pixels down; rolled `q` left side up it tilts, lower on the left by
    // `tan(q)` pixels a column.
    let track = straight_track();
    let pitches = [-6.0, -4.0, -2.0, 0.0, 2.0, 4.0, 6.0];
    let rolls = [-8.0, 0.0, 8.0];
    let Some(mut r) = renderer(&track, pitches.len() + rolls.len(), RenderConfig::default()) else { return };
    let mut cams: Vec<Camera> = pitches.iter().map(|&p| posed(&track, 100.0, 0.0, p, 0.0)).collect();
    cams.extend(rolls.iter().map(|&q| posed(&track, 100.0, 0.0, 0.0, q)));
    let out = render(&mut r, &cams);
    let seen: Vec<Seen> = images(&out).collect();
    let f = focal_px();
    let mut rows = Vec::new();
    for (img, &pitch) in seen.iter().zip(&pitches) {
        let horizon = img.horizon(0..W);
        // The first row whose centre lies below the horizon line.
        let line = MID as f64 + f * pitch.to_radians().tan();
        let expected = (line - 0.5).floor() + 1.0;
        println!("pitch {pitch:+} deg: sky ends at row {horizon} (pinhole: horizon at {line:.2}, first row below it {expected})");
        assert!((horizon - expected).abs() <= 1.0, "pitch {pitch}: sky ends at row {horizon}, a pinhole puts the first row below the horizon at {expected}");
        if pitch == 0.0 {
            assert_eq!(horizon, MID as f64, "level camera: the sky should end at row {MID}");
        }
        rows.push(horizon);
    }
    assert!(strictly_increasing(&rows), "the horizon does not move down monotonically as the nose goes up: {rows:?}");
    let points: Vec<(f64, f64)> = pitches.iter().copied().zip(rows.iter().copied()).collect();
    let (_, per_degree) = fit(&points);
    let expected = f * 1f64.to_radians();
    println!("{per_degree:.3} rows per degree of pitch (pinhole, small angles: {expected:.3})");
    assert!((per_degree / expected - 1.0).abs() < 0.15, "the horizon moves {per_degree:.3} rows a degree of pitch, a pinhole gives {expected:.3}");

    for (img, &roll) in seen[pitches.len()..].iter().zip(&rolls) {
        let (left, right) = (img.horizon(0..16), img.horizon(W - 16..W));
        // Between the blocks' middle columns (8 and 56): 48 columns.
        let expected = 48.0 * roll.to_radians().tan();
        println!("roll {roll:+} deg: horizon at row {left} on the left, {right} on the right (pinhole: {expected:+.2} rows lower on the left)");
        assert!(
            ((left - right) - expected).abs() <= 1.5,
            "roll {roll}: the horizon is {:+} rows lower on the left than on the right, a pinhole gives {expected:+.2}",
            left - right
        );
    }
}

/// Deterministic pseudo-random numbers in [0, 1) (SplitMix64).
struct Rng(u64);

impl Rng {
    fn unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
}

/// Renders 256 cameras anywhere on `track` (any `s`, on the road or the run-off, most looking
/// roughly along the track, every fourth in any direction, pitched a little) with culling and
/// without, and asserts the images are identical.
fn culling_is_invisible_on(track: &Track, name: &str) {
    const N: usize = 256;
    let Some(mut r) = renderer(track, N, RenderConfig::default()) else { return };
    let mut rng = Rng(name.bytes().fold(0xC011_1D0E, |h, b| h.rotate_left(8) ^ b as u64));
    let half = track.width() / 2.0;
    let mut poses = Vec::with_capacity(N);
    let cams: Vec<Camera> = (0..N)
        .map(|i| {
            let s = rng.range(0.0, track.length());
            let lateral = rng.range(-half - 4.0, half + 4.0);
            let yaw = if i % 4 == 0 { rng.range(-180.0, 180.0) } else { rng.range(-35.0, 35.0) };
            let pitch = rng.range(-3.0, 3.0);
            poses.push((s, lateral, yaw));
            let base = Camera::on_track(track, s, lateral, EYE);
            Camera::from_euler(base.position, track.pose_at(s).heading + yaw.to_radians(), pitch.to_radians(), 0.0)
        })
        .collect();
    let culled = render(&mut r, &cams);
    let culled_triangles = r.last_triangles();
    r.set_culling(false);
    let full = render(&mut r, &cams);
    let full_triangles = r.last_triangles();
    r.set_culling(true);
    assert!(render(&mut r, &cams) == culled, "{name}: culling again gave other images");
    println!("{name}: {culled_triangles} triangles drawn with culling, {full_triangles} without");
    assert!(2 * full_triangles > 3 * culled_triangles, "{name}: culling hardly removed anything");
    let mut bad = Vec::new();
    for (i, (a, b)) in culled.chunks_exact(3 * PLANE).zip(full.chunks_exact(3 * PLANE)).enumerate() {
        let differ = (0..PLANE).filter(|&p| (0..3).any(|c| a[c * PLANE + p] != b[c * PLANE + p])).count();
        if differ > 0 {
            bad.push((i, differ));
        }
    }
    for &(i, differ) in bad.iter().take(12) {
        let (s, lateral, yaw) = poses[i];
        println!("{name}: view {i} (s {s:.1} m, lateral {lateral:+.1} m, yaw {yaw:+.0} deg): {differ} pixels differ");
    }
    let total: usize = bad.iter().map(|b| b.1).sum();
    assert!(bad.is_empty(), "{name}: culling changed {total} pixels in {} of {N} views", bad.len());
}

#[test]
fn culling_never_removes_what_a_full_draw_shows() {
    // dirl-speedway has elevation and banking; g-track-1 (TORCS) hills and walls.
    culling_is_invisible_on(&Track::load("dirl-speedway").unwrap(), "dirl-speedway");
    culling_is_invisible_on(&Track::load("dirl-technical").unwrap(), "dirl-technical");
    if let Some(track) = shared_track("g-track-1") {
        culling_is_invisible_on(&track, "g-track-1");
    }
}
