//! Per-view visual randomisation ([`ViewLook`]): off, the images are the baked colours byte
//! for byte; on, each view of one pass gets its own look, the road stays a grey road, and the
//! camera jitter moves the horizon by a row or two at most.

mod common;

use common::{render, renderer, straight_track};
use dirl_render::batch::{MAX_PITCH_JITTER_DEG, ViewLook};
use dirl_render::scene::Appearance;
use dirl_render::{Camera, RenderConfig};

const W: usize = 64;
const H: usize = 64;
const PLANE: usize = W * H;
const EYE: f64 = 1.1;

fn pixel(img: &[u8], x: usize, y: usize) -> [i32; 3] {
    let p = y * W + x;
    [img[p] as i32, img[PLANE + p] as i32, img[2 * PLANE + p] as i32]
}

/// Mean of each channel over columns `xs` and rows `ys`.
fn mean(img: &[u8], xs: std::ops::Range<usize>, ys: std::ops::Range<usize>) -> [f64; 3] {
    let mut sum = [0.0; 3];
    let n = (xs.len() * ys.len()) as f64;
    for y in ys {
        for x in xs.clone() {
            let p = pixel(img, x, y);
            for c in 0..3 {
                sum[c] += p[c] as f64 / n;
            }
        }
    }
    sum
}

fn saturation(c: [f64; 3]) -> f64 {
    c.iter().cloned().fold(f64::MIN, f64::max) - c.iter().cloned().fold(f64::MAX, f64::min)
}

fn render_looks(r: &mut dirl_render::BatchRenderer, cams: &[Camera], looks: Option<&[ViewLook]>) -> Vec<u8> {
    let mut out = vec![0u8; cams.len() * r.image_bytes()];
    r.render_looks(cams, &vec![0; cams.len()], looks, &mut out).unwrap();
    out
}

#[test]
fn without_looks_the_road_has_its_baked_colour_exactly() {
    // The road 2 m ahead is within the fog's start: its pixels are the vertex colour baked by
    // scene.rs for the fixed look (asphalt lit from a flat road's normal), to the byte.
    let track = straight_track();
    let Some(mut r) = renderer(&track, 1, RenderConfig::default()) else { return };
    let cams = [Camera::on_track(&track, 100.0, 0.0, EYE)];
    let plain = render(&mut r, &cams);
    assert_eq!(plain, render_looks(&mut r, &cams, None));
    let look = Appearance::torcs();
    let k = look.ambient + (1.0 - look.ambient) * look.light[2];
    let want = look.asphalt.map(|v| ((v * k).clamp(0.0, 1.0) * 255.0 + 0.5) as u8 as i32);
    assert_eq!(pixel(&plain, 32, 58), want);
    // The identity look goes through the relighting path: the same colours within rounding.
    let id = render_looks(&mut r, &cams, Some(&[ViewLook::IDENTITY]));
    let diff = plain.iter().zip(&id).map(|(a, b)| (*a as i32 - *b as i32).abs()).max().unwrap();
    assert!(diff <= 3, "the identity look changes a pixel by {diff}");
}

#[test]
fn each_view_of_one_pass_gets_its_own_look() {
    let track = straight_track();
    let n = 8;
    let Some(mut r) = renderer(&track, n, RenderConfig::default()) else { return };
    let cam = Camera::on_track(&track, 100.0, 0.0, EYE);
    let cams = vec![cam; n];
    let looks: Vec<ViewLook> = (0..n as u64).map(|i| ViewLook { eye_dz: 0.0, pitch: 0.0, ..ViewLook::draw(7, i, 0, 1.0) }).collect();
    let out = render_looks(&mut r, &cams, Some(&looks));
    let means: Vec<[f64; 3]> = out.chunks_exact(3 * PLANE).map(|img| mean(img, 0..W, 0..H)).collect();
    for i in 0..n {
        for j in 0..i {
            let d: f64 = (0..3).map(|c| (means[i][c] - means[j][c]).abs()).sum();
            assert!(d > 1.0, "views {i} and {j} look alike: mean colours {:?} and {:?}", means[i], means[j]);
        }
    }
    // The same looks again: the same bytes.
    assert_eq!(out, render_looks(&mut r, &cams, Some(&looks)));
}

#[test]
fn under_any_look_the_road_is_greyer_than_the_grass() {
    // 64 looks at full strength; cameras on the centre line (road at the bottom centre) and
    // 8.5 m off it over the run-off (grass there).
    let track = straight_track();
    let n = 64;
    let Some(mut r) = renderer(&track, 2 * n, RenderConfig::default()) else { return };
    let mut cams = vec![Camera::on_track(&track, 100.0, 0.0, EYE); n];
    cams.extend(vec![Camera::on_track(&track, 100.0, 8.5, EYE); n]);
    let mut looks: Vec<ViewLook> = (0..n as u64).map(|i| ViewLook::draw(3, i, i % 5, 1.0)).collect();
    looks.extend(looks.clone());
    let cams: Vec<Camera> = cams.iter().zip(&looks).map(|(c, l)| l.jitter(*c)).collect();
    let out = render_looks(&mut r, &cams, Some(&looks));
    let imgs: Vec<&[u8]> = out.chunks_exact(3 * PLANE).collect();
    for i in 0..n {
        let road = mean(imgs[i], 24..40, H - 12..H);
        let grass = mean(imgs[n + i], 24..40, H - 12..H);
        assert!(saturation(road) < 25.0, "look {i}: the road is coloured {road:?}");
        assert!(saturation(road) + 15.0 < saturation(grass), "look {i}: road {road:?} against grass {grass:?}");
    }
}

/// Rows of sky (blue well above red) in the outer columns, on average.
fn sky_rows(img: &[u8]) -> f64 {
    let cols = [0usize, 1, 2, 61, 62, 63];
    let rows: usize = cols.iter().map(|&x| (0..H).take_while(|&y| { let p = pixel(img, x, y); p[2] > p[0] + 25 }).count()).sum();
    rows as f64 / cols.len() as f64
}

#[test]
fn camera_jitter_moves_the_horizon_by_a_row_or_two() {
    let track = straight_track();
    let Some(mut r) = renderer(&track, 3, RenderConfig::default()) else { return };
    let cam = Camera::on_track(&track, 100.0, 0.0, EYE);
    let pitch = MAX_PITCH_JITTER_DEG.to_radians();
    let looks = [
        ViewLook::IDENTITY,
        ViewLook { eye_dz: 0.1, pitch, ..ViewLook::IDENTITY },
        ViewLook { eye_dz: -0.1, pitch: -pitch, ..ViewLook::IDENTITY },
    ];
    let cams: Vec<Camera> = looks.iter().map(|l| l.jitter(cam)).collect();
    let out = render_looks(&mut r, &cams, Some(&looks));
    let rows: Vec<f64> = out.chunks_exact(3 * PLANE).map(sky_rows).collect();
    println!("sky rows: level {}, nose up {}, nose down {}", rows[0], rows[1], rows[2]);
    // Nose up shows more sky, nose down less; by a row or two (1.5 degrees of a 65 degree
    // wide, square view is 1.5 rows of 64).
    assert!(rows[1] > rows[0] && rows[2] < rows[0], "{rows:?}");
    assert!((rows[1] - rows[0]).abs() <= 3.0 && (rows[2] - rows[0]).abs() <= 3.0, "{rows:?}");
}
