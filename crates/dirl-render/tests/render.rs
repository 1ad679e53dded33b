//! The renderer end to end on the machine's adapter (Mesa's lavapipe/llvmpipe without a GPU).
//!
//! Without any adapter these tests fail with the reason when `CI=true`, and print
//! `SKIP: ...` and pass otherwise.

mod common;

use common::{curve_track, render, renderer};
use dirl_render::{BatchRenderer, Camera, RenderConfig, RenderError};
use dirl_sim::Track;

const W: usize = 64;
const H: usize = 64;
const PLANE: usize = W * H;

/// Mean colour of a rectangle of one channel-first image.
fn mean_rgb(img: &[u8], x0: usize, x1: usize, y0: usize, y1: usize) -> [f64; 3] {
    let mut sum = [0.0; 3];
    for (c, s) in sum.iter_mut().enumerate() {
        for y in y0..y1 {
            for x in x0..x1 {
                *s += img[c * PLANE + y * W + x] as f64;
            }
        }
    }
    let n = ((x1 - x0) * (y1 - y0)) as f64;
    sum.map(|s| s / n)
}

fn mean_abs_diff(a: &[u8], b: &[u8]) -> f64 {
    a.iter().zip(b).map(|(&x, &y)| (x as f64 - y as f64).abs()).sum::<f64>() / a.len() as f64
}

/// One image flipped left to right.
fn mirrored(img: &[u8]) -> Vec<u8> {
    let mut out = vec![0u8; img.len()];
    for c in 0..3 {
        for y in 0..H {
            for x in 0..W {
                out[c * PLANE + y * W + x] = img[c * PLANE + y * W + (W - 1 - x)];
            }
        }
    }
    out
}

#[test]
fn road_below_sky_above() {
    let track = Track::load("dirl-speedway").unwrap();
    let Some(mut r) = renderer(&track, 1, RenderConfig::default()) else { return };
    let img = render(&mut r, &[Camera::on_track(&track, 30.0, 0.0, 1.1)]);
    let road = mean_rgb(&img, 24, 40, 52, 64);
    let grey = (road[0] - road[2]).abs() < 20.0 && (road[0] - road[1]).abs() < 20.0;
    assert!(grey && road[0] > 50.0 && road[0] < 150.0, "bottom centre should be asphalt grey, is {road:?}");
    let sky = mean_rgb(&img, 0, 64, 0, 8);
    assert!(sky[2] > sky[0] + 40.0 && sky[2] > 150.0, "top should be sky blue, is {sky:?}");
    // Not one flat colour: some variety in the whole image.
    let distinct: std::collections::HashSet<[u8; 3]> =
        (0..PLANE).map(|p| [img[p], img[PLANE + p], img[2 * PLANE + p]]).collect();
    assert!(distinct.len() > 20, "only {} distinct colours", distinct.len());
}

#[test]
fn moving_forward_changes_the_image() {
    let track = Track::load("dirl-technical").unwrap();
    let Some(mut r) = renderer(&track, 2, RenderConfig::default()) else { return };
    let out = render(&mut r, &[Camera::on_track(&track, 100.0, 0.0, 1.1), Camera::on_track(&track, 106.0, 0.0, 1.1)]);
    let (a, b) = out.split_at(3 * PLANE);
    let d = mean_abs_diff(a, b);
    assert!(d > 0.5, "6 m forward changed the image by only {d}");
}

#[test]
fn mirrored_curves_give_mirrored_images() {
    let (left, right) = (curve_track("lft"), curve_track("rgt"));
    let Some(mut rl) = renderer(&left, 1, RenderConfig::default()) else { return };
    let mut rr = renderer(&right, 1, RenderConfig::default()).unwrap();
    // On the axis, 15 m before the curve.
    let (cl, cr) = (Camera::on_track(&left, 85.0, 0.0, 1.1), Camera::on_track(&right, 85.0, 0.0, 1.1));
    assert_eq!(cl, cr);
    let (il, ir) = (render(&mut rl, &[cl]), render(&mut rr, &[cr]));
    let same = mean_abs_diff(&il, &mirrored(&ir));
    let plain = mean_abs_diff(&il, &ir);
    println!("left vs mirrored right: {same:.2}, left vs right: {plain:.2}");
    assert!(same < 4.0, "a left curve and its mirror image differ by {same} (mean per byte)");
    assert!(plain > 3.0 * same, "the curve's direction hardly shows: {plain} vs mirrored {same}");
}

/// Pixels (of `W x H`) where two channel-first images differ in any channel.
fn differing_pixels(a: &[u8], b: &[u8]) -> usize {
    (0..PLANE).filter(|&p| (0..3).any(|c| a[c * PLANE + p] != b[c * PLANE + p])).count()
}

#[test]
fn one_view_or_sixty_four_give_the_same_image() {
    // A view lands on a different atlas tile in a batch than alone; the rasteriser computes
    // window coordinates in floating point, so a vertex exactly on a sub-pixel boundary can
    // snap differently at another tile offset: allow a few edge pixels, nothing more.
    let track = Track::load("dirl-technical").unwrap();
    let Some(mut big) = renderer(&track, 64, RenderConfig::default()) else { return };
    let mut small = renderer(&track, 1, RenderConfig::default()).unwrap();
    let cams: Vec<Camera> = (0..64).map(|i| Camera::on_track(&track, 27.0 * i as f64, (i % 5) as f64 - 2.0, 1.1)).collect();
    let batch = render(&mut big, &cams);
    let mut total = 0;
    for i in 0..64 {
        let one = render(&mut small, &cams[i..=i]);
        let in_batch = &batch[i * 3 * PLANE..(i + 1) * 3 * PLANE];
        let d = differing_pixels(in_batch, &one);
        assert!(d <= 12, "view {i}: {d} of {PLANE} pixels differ between N=64 and N=1");
        total += d;
        // The same tile (index 0 of a call) gives the same bytes in either renderer.
        let alone = render(&mut big, &cams[i..=i]);
        assert!(alone == one, "view {i} differs between two renderers at the same tile");
    }
    println!("{total} of {} pixels differ between N=64 and N=1", 64 * PLANE);
    assert!(total <= 64 * PLANE / 1000, "{total} pixels differ between N=64 and N=1");
}

#[test]
fn same_camera_same_bytes() {
    let track = Track::load("dirl-spirals").unwrap();
    let Some(mut r) = renderer(&track, 8, RenderConfig::default()) else { return };
    let cams: Vec<Camera> = (0..8).map(|i| Camera::on_track(&track, 40.0 * i as f64 + 3.0, 1.0, 1.1)).collect();
    let a = render(&mut r, &cams);
    let b = render(&mut r, &cams);
    assert!(a == b, "the same cameras gave different bytes");
    let mut r2 = renderer(&track, 8, RenderConfig::default()).unwrap();
    assert!(render(&mut r2, &cams) == a, "a second renderer gave different bytes");
}

#[test]
fn appearance_seed_changes_the_look_deterministically() {
    let track = Track::load("dirl-speedway").unwrap();
    let cam = [Camera::on_track(&track, 200.0, 0.0, 1.1)];
    let Some(mut plain) = renderer(&track, 1, RenderConfig::default()) else { return };
    let seeded = |seed| RenderConfig { appearance_seed: Some(seed), ..Default::default() };
    let mut a = renderer(&track, 1, seeded(7)).unwrap();
    let mut b = renderer(&track, 1, seeded(7)).unwrap();
    let mut c = renderer(&track, 1, seeded(8)).unwrap();
    let (p, ia, ib, ic) = (render(&mut plain, &cam), render(&mut a, &cam), render(&mut b, &cam), render(&mut c, &cam));
    assert!(ia == ib, "the same seed gave different images");
    assert!(mean_abs_diff(&p, &ia) > 2.0);
    assert!(mean_abs_diff(&ia, &ic) > 2.0);
}

#[test]
fn other_sizes_and_shapes() {
    let track = Track::load("dirl-speedway").unwrap();
    // 100 px rows are not a multiple of the copy alignment: exercises the row padding.
    let cfg = RenderConfig { width: 100, height: 60, ..Default::default() };
    let Some(mut r) = renderer(&track, 5, cfg) else { return };
    assert_eq!(r.image_bytes(), 3 * 100 * 60);
    let cams: Vec<Camera> = (0..5).map(|i| Camera::on_track(&track, 50.0 * i as f64, 0.0, 1.1)).collect();
    let out = render(&mut r, &cams);
    assert_eq!(out.len(), 5 * 3 * 100 * 60);
    let plane = 100 * 60;
    for i in 0..5 {
        let img = &out[i * 3 * plane..(i + 1) * 3 * plane];
        let (top_b, top_r) = (img[2 * plane + 50] as i32, img[50] as i32);
        assert!(top_b > top_r + 40, "view {i}: top is not sky");
        let px = 59 * 100 + 50;
        let (r_, g_, b_) = (img[px] as i32, img[plane + px] as i32, img[2 * plane + px] as i32);
        assert!((r_ - b_).abs() < 20 && (r_ - g_).abs() < 20, "view {i}: bottom is not road");
    }
    // Fewer views than the maximum, and none.
    assert!(render(&mut r, &cams[..2]) == out[..2 * 3 * plane], "a smaller batch changed views 0 and 1");
    assert!(render(&mut r, &[]).is_empty());
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let track = Track::load("dirl-speedway").unwrap();
    let Some(mut r) = renderer(&track, 2, RenderConfig::default()) else { return };
    let cam = Camera::on_track(&track, 10.0, 0.0, 1.1);
    let mut small = vec![0u8; 10];
    let e = r.render(&[cam], &mut small).unwrap_err();
    assert!(matches!(e, RenderError::BadOutput { .. }), "{e}");
    assert!(e.to_string().contains("expected 12288"), "{e}");
    let mut out = vec![0u8; 3 * 3 * PLANE];
    let e = r.render(&[cam, cam, cam], &mut out).unwrap_err();
    assert!(matches!(e, RenderError::TooManyViews { requested: 3, max: 2 }), "{e}");
    let mut out = vec![0u8; 3 * PLANE];
    let nan = Camera { position: [f32::NAN, 0.0, 0.0], ..cam };
    let e = r.render(&[nan], &mut out).unwrap_err();
    assert!(matches!(e, RenderError::BadCamera { index: 0, .. }), "{e}");
    let zero = Camera { rotation: [0.0; 4], ..cam };
    assert!(r.render(&[zero], &mut out).is_err());
    // The renderer still works afterwards.
    r.render(&[cam], &mut out).unwrap();

    let bad = |cfg: RenderConfig, max| BatchRenderer::new(&track, max, cfg).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(bad(RenderConfig { width: 0, ..Default::default() }, 1).contains("bad image size"));
    assert!(bad(RenderConfig { hfov_deg: 0.0, ..Default::default() }, 1).contains("field of view"));
    assert!(bad(RenderConfig::default(), 0).contains("max_views"));
    assert!(bad(RenderConfig { backend: Some("metal".into()), ..Default::default() }, 1).contains("unknown render backend"));
    assert!(bad(RenderConfig::default(), 10_000_000).contains("max_views"));
    let big = RenderConfig { width: 4096, height: 4096, ..Default::default() };
    assert!(bad(big, 64).contains("do not fit"));
}

#[test]
fn explicit_backends() {
    let track = Track::load("dirl-speedway").unwrap();
    let cam = [Camera::on_track(&track, 30.0, 0.0, 1.1)];
    for name in ["vulkan", "gl"] {
        let cfg = RenderConfig { backend: Some(name.into()), ..Default::default() };
        match BatchRenderer::new(&track, 1, cfg) {
            Ok(mut r) => {
                let img = render(&mut r, &cam);
                let sky = mean_rgb(&img, 0, 64, 0, 8);
                assert!(sky[2] > sky[0] + 40.0, "{}: top is not sky: {sky:?}", r.adapter_info());
                println!("{name}: {}", r.adapter_info());
            }
            Err(e @ RenderError::NoAdapter { .. }) => println!("SKIP: backend {name}: {e}"),
            Err(e) => panic!("backend {name}: {e}"),
        }
    }
}
