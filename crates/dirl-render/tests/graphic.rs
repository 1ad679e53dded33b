//! A track file's `Graphic` section in the images: a dark background and a dim light make a
//! darker image, the light comes from where `light position` puts it, the most common
//! values of torcs-data keep the fixed look, per-view visual randomisation still works on
//! top, and torcs-data tracks whose files differ look different.
//!
//! The torcs-data test needs torcs-data or `../shared/tracks`: without them it prints
//! `SKIP: ...` and passes, except under `CI=true`, where it fails.

mod common;

use common::{render, renderer, shared_track};
use dirl_render::batch::ViewLook;
use dirl_render::{BatchRenderer, Camera, RenderConfig};
use dirl_sim::Track;

const W: usize = 64;
const H: usize = 64;
const PLANE: usize = W * H;
const EYE: f64 = 1.1;

/// A 12 m wide 500 m straight with 5 m sides and walls; `graphic` goes into a `Graphic`
/// section (none when empty).
fn straight(graphic: &str) -> Track {
    let graphic = if graphic.is_empty() { String::new() } else { format!(r#"<section name="Graphic">{graphic}</section>"#) };
    let xml = format!(
        r#"<?xml version="1.0"?>
<params name="test"><section name="Header"><attstr name="name" val="graphic"/></section>{graphic}
  <section name="Main Track"><attnum name="width" unit="m" val="12"/>
    <section name="Left Side"><attnum name="width" unit="m" val="5"/></section>
    <section name="Right Side"><attnum name="width" unit="m" val="5"/></section>
    <section name="Left Barrier"><attstr name="style" val="wall"/></section>
    <section name="Right Barrier"><attstr name="style" val="wall"/></section>
    <section name="Track Segments">
      <section name="a"><attstr name="type" val="str"/><attnum name="lg" unit="m" val="500"/></section>
    </section></section></params>"#
    );
    Track::from_xml(&xml, "graphic.xml").unwrap()
}

/// `Graphic` attributes: background colour, ambient and diffuse colours (grey), light position.
fn graphic(background: [f64; 3], ambient: f64, diffuse: f64, light: [f64; 3]) -> String {
    let mut s = String::new();
    let mut num = |name: &str, v: f64| s.push_str(&format!(r#"<attnum name="{name}" val="{v}"/>"#));
    for (c, v) in ["R", "G", "B"].iter().zip(background) {
        num(&format!("background color {c}"), v);
    }
    for c in ["R", "G", "B"] {
        num(&format!("ambient color {c}"), ambient);
        num(&format!("diffuse color {c}"), diffuse);
    }
    for (c, v) in ["x", "y", "z"].iter().zip(light) {
        num(&format!("light position {c}"), v);
    }
    s
}

/// The most common values in torcs-data (g-track-1, aalborg, ...), the light where the fixed
/// look has it.
fn reference() -> String {
    graphic([0.5, 0.5, 0.55], 0.2, 1.0, [3500.0, 2500.0, 9000.0])
}

/// Mean brightness (all channels) over columns `xs` and rows `ys`.
fn brightness(img: &[u8], xs: std::ops::Range<usize>, ys: std::ops::Range<usize>) -> f64 {
    let mut sum = 0.0;
    for y in ys.clone() {
        for x in xs.clone() {
            for c in 0..3 {
                sum += img[c * PLANE + y * W + x] as f64;
            }
        }
    }
    sum / (3 * xs.len() * ys.len()) as f64
}

fn view(track: &Track, looks: Option<&[ViewLook]>) -> Option<Vec<u8>> {
    let mut r: BatchRenderer = renderer(track, 1, RenderConfig::default())?;
    let cams = [Camera::on_track(track, 100.0, 0.0, EYE)];
    let mut out = vec![0u8; r.image_bytes()];
    match looks {
        None => out = render(&mut r, &cams),
        Some(l) => r.render_looks(&cams, &[0], Some(l), &mut out).unwrap(),
    }
    Some(out)
}

#[test]
fn a_dark_sky_and_a_dim_light_make_a_darker_image() {
    let Some(day) = view(&straight(""), None) else { return };
    let night = view(&straight(&graphic([0.03, 0.03, 0.08], 0.0, 0.1, [0.0, 0.0, 1000.0])), None).unwrap();
    let (sky_day, sky_night) = (brightness(&day, 0..W, 0..20), brightness(&night, 0..W, 0..20));
    let (road_day, road_night) = (brightness(&day, 16..48, 52..H), brightness(&night, 16..48, 52..H));
    eprintln!("sky {sky_day:.1} -> {sky_night:.1}, road {road_day:.1} -> {road_night:.1}");
    assert!(sky_night < 0.2 * sky_day, "sky {sky_day:.1} -> {sky_night:.1}");
    assert!(road_night < 0.6 * road_day, "road {road_day:.1} -> {road_night:.1}");
    assert!(brightness(&night, 0..W, 0..H) < 0.5 * brightness(&day, 0..W, 0..H));
}

#[test]
fn the_most_common_torcs_values_keep_the_fixed_look() {
    let Some(plain) = view(&straight(""), None) else { return };
    let reference = view(&straight(&reference()), None).unwrap();
    let worst = plain.iter().zip(&reference).map(|(a, b)| (*a as i32 - *b as i32).abs()).max().unwrap();
    assert!(worst <= 1, "a byte differs by {worst}");
}

#[test]
fn the_light_comes_from_where_the_file_puts_it() {
    // A low light from the left (+y) lights the right wall's face (it faces the road, -y is
    // away from the light for the left wall), and one from the right the left wall's.
    let from = |y: f64| view(&straight(&graphic([0.5, 0.5, 0.55], 0.2, 1.0, [0.0, y, 2000.0])), None);
    let Some(left) = from(10_000.0) else { return };
    let right = from(-10_000.0).unwrap();
    // The walls show near the horizon at the image's sides.
    let rows = 30..38;
    let tilt = |img: &[u8]| brightness(img, 0..12, rows.clone()) - brightness(img, 52..W, rows.clone());
    let (a, b) = (tilt(&left), tilt(&right));
    eprintln!("left half minus right half: light from the left {a:.1}, from the right {b:.1}");
    assert!(a < -5.0 && b > 5.0, "{a:.1}, {b:.1}");
}

#[test]
fn visual_randomisation_works_on_top_of_the_files_light() {
    let look = ViewLook::draw(7, 0, 0, 1.0);
    let Some(day) = view(&straight(""), Some(&[look])) else { return };
    let dim = straight(&graphic([0.1, 0.1, 0.15], 0.05, 0.2, [0.0, 0.0, 1000.0]));
    let night = view(&dim, Some(&[look])).unwrap();
    assert_eq!(night, view(&dim, Some(&[look])).unwrap(), "deterministic");
    assert_ne!(night, view(&dim, None).unwrap(), "the view's look changes the image");
    assert!(brightness(&night, 0..W, 0..H) < 0.6 * brightness(&day, 0..W, 0..H));
}

#[test]
fn torcs_data_tracks_whose_files_differ_look_different() {
    // alpine-2's background (0.82, 0.85, 0.95) is a light haze, e-track-5's (0.28, 0.44, 0.75)
    // a deep blue: their skies differ as their files do.
    let (Some(alpine), Some(etrack)) = (shared_track("alpine-2"), shared_track("e-track-5")) else { return };
    let sky = |t: &Track| {
        let img = view(t, None)?;
        Some([0, 1, 2].map(|c| (0..8 * W).map(|p| img[c * PLANE + p] as f64).sum::<f64>() / (8 * W) as f64))
    };
    let Some(a) = sky(&alpine) else { return };
    let e = sky(&etrack).unwrap();
    eprintln!("sky alpine-2 {a:?}, e-track-5 {e:?}");
    assert!(a[0] > e[0] + 40.0 && a[1] > e[1] + 30.0, "alpine-2 {a:?}, e-track-5 {e:?}");
}
