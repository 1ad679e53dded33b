//! The surfaces a track file names, in the images: a dirt road looks like dirt and an
//! asphalt one grey, kerbs lie where a border says `curb` and nowhere else on such a track,
//! and a side whose file names sand shows sand where its neighbour shows grass.
//!
//! Pixels are classified by colour in the fixed appearance (`appearance_seed: None`). The
//! tests on TORCS's own files (dirt-1, g-track-1) need torcs-data or `../shared/tracks`:
//! without them they print `SKIP: ...` and pass, except under `CI=true`, where they fail.

mod common;

use common::{render, renderer, shared_track};
use dirl_render::{Camera, RenderConfig};
use dirl_sim::Track;

const W: usize = 64;
const H: usize = 64;
const PLANE: usize = W * H;
const EYE: f64 = 1.1;

/// What a pixel shows, from its colour in the fixed appearance.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Class {
    /// Neutral grey (asphalt, lit 92, 92, 98).
    Grey,
    /// Brown, red above green above blue (dirt, lit about 130, 98, 65).
    Dirt,
    KerbRed,
    Grass,
    Sand,
    Other,
}

fn classify(r: u8, g: u8, b: u8) -> Class {
    let (r, g, b) = (r as i32, g as i32, b as i32);
    if (60..=140).contains(&r) && (g - r).abs() <= 8 && (-4..=18).contains(&(b - r)) {
        Class::Grey
    } else if r >= 150 && g <= 80 && b <= 80 {
        Class::KerbRed
    } else if g >= 100 && g >= r + 35 && g >= b + 50 {
        Class::Grass
    } else if r >= 160 && g >= 140 && r > g && r >= b + 50 {
        Class::Sand
    } else if (80..160).contains(&r) && r >= g + 18 && g >= b + 18 {
        Class::Dirt
    } else {
        Class::Other
    }
}

/// The share of pixels of `class` in columns `xs` and rows `ys` of the channel-first image
/// `img`.
fn share(img: &[u8], class: Class, xs: std::ops::Range<usize>, ys: std::ops::Range<usize>) -> f64 {
    let n = (xs.len() * ys.len()) as f64;
    let hits = ys
        .flat_map(|y| xs.clone().map(move |x| y * W + x))
        .filter(|&p| classify(img[p], img[PLANE + p], img[2 * PLANE + p]) == class)
        .count();
    hits as f64 / n
}

/// The bottom-centre of an image: the road 1.7 to 2.7 m ahead of a camera on the centre line.
const BOTTOM: std::ops::Range<usize> = H - 12..H;
const CENTRE: std::ops::Range<usize> = 24..40;

#[test]
fn a_dirt_track_has_a_dirt_road_and_an_asphalt_track_a_grey_one() {
    // dirt-1 names `dirt` for its road, g-track-1 `asphalt-lines` and friends.
    for (name, class) in [("dirt-1", Class::Dirt), ("g-track-1", Class::Grey)] {
        let Some(track) = shared_track(name) else { continue };
        let Some(mut r) = renderer(&track, 4, RenderConfig::default()) else { return };
        let cams: Vec<Camera> = (0..4).map(|i| Camera::on_track(&track, track.length() * (i as f64 + 0.1) / 4.0, 0.0, EYE)).collect();
        let out = render(&mut r, &cams);
        for (i, img) in out.chunks_exact(3 * PLANE).enumerate() {
            let got = share(img, class, CENTRE, BOTTOM);
            let p = (img[(H - 6) * W + 32], img[PLANE + (H - 6) * W + 32], img[2 * PLANE + (H - 6) * W + 32]);
            println!("{name} view {i}: {:.0} % of the bottom centre {class:?}, pixel {p:?}", 100.0 * got);
            assert!(got >= 0.9, "{name} view {i}: only {:.0} % of the bottom centre is {class:?} (pixel {p:?})", 100.0 * got);
        }
    }
}

/// A flat 12 m wide straight track with 5 m sides and walls: segment `a` (200 m) has 2 m
/// curb borders, segment `b` (400 m) plan borders (the width carries over) and sand on its
/// right side; the main track names grass for both sides.
fn bordered_track() -> Track {
    let xml = r#"<?xml version="1.0" encoding="UTF-8"?>
<params name="test" type="param" mode="mw">
  <section name="Header"><attstr name="name" val="test-borders"/><attstr name="category" val="road"/></section>
  <section name="Main Track">
    <attnum name="width" unit="m" val="12"/>
    <attstr name="surface" val="asphalt2-lines"/>
    <section name="Left Side"><attnum name="width" unit="m" val="5"/><attstr name="surface" val="grass"/></section>
    <section name="Right Side"><attnum name="width" unit="m" val="5"/><attstr name="surface" val="grass"/></section>
    <section name="Left Barrier"><attstr name="style" val="wall"/></section>
    <section name="Right Barrier"><attstr name="style" val="wall"/></section>
    <section name="Track Segments">
      <section name="a"><attstr name="type" val="str"/><attnum name="lg" unit="m" val="200"/>
        <section name="Left Border"><attstr name="style" val="curb"/><attnum name="width" val="2"/>
          <attstr name="surface" val="curb-5cm-l"/></section>
        <section name="Right Border"><attstr name="style" val="curb"/><attnum name="width" val="2"/>
          <attstr name="surface" val="curb-5cm-r"/></section>
      </section>
      <section name="b"><attstr name="type" val="str"/><attnum name="lg" unit="m" val="400"/>
        <section name="Left Border"><attstr name="style" val="plan"/><attstr name="surface" val="grass"/></section>
        <section name="Right Border"><attstr name="style" val="plan"/><attstr name="surface" val="grass"/></section>
        <section name="Right Side"><attstr name="surface" val="side-sand"/></section>
      </section>
    </section>
  </section>
</params>"#;
    Track::from_xml(xml, "test-borders").unwrap()
}

#[test]
fn kerbs_lie_where_a_border_says_curb_and_only_there() {
    // Cameras over the left and right borders (7 m off the centre line, the borders span 6 to
    // 8 m), in the curb segment (s = 20) and in the plan one (s = 250), looking along the
    // track: red kerb blocks fill the lower half ahead in the first, none in the second.
    let track = bordered_track();
    let Some(mut r) = renderer(&track, 4, RenderConfig::default()) else { return };
    let cams: Vec<Camera> = [(20.0, 7.0), (20.0, -7.0), (250.0, 7.0), (250.0, -7.0)]
        .iter()
        .map(|&(s, l)| Camera::on_track(&track, s, l, EYE))
        .collect();
    let out = render(&mut r, &cams);
    let red: Vec<f64> = out.chunks_exact(3 * PLANE).map(|img| share(img, Class::KerbRed, 0..W, H / 2..H)).collect();
    let pct: Vec<String> = red.iter().map(|r| format!("{:.1} %", 100.0 * r)).collect();
    println!("kerb red in the lower half (curb left, right, plan left, right): {pct:?}");
    assert!(red[0] > 0.03 && red[1] > 0.03, "too little kerb red over the curb borders: {red:?}");
    assert!(red[2] == 0.0 && red[3] == 0.0, "kerb red over the plan borders: {red:?}");
}

#[test]
fn a_side_shows_the_surface_its_file_names() {
    // Segment b names sand for its right side; its left side, and both sides of segment a,
    // keep the main track's grass. Cameras 9.5 m off the centre line, over the run-off
    // (8 to 11 m), see it under them.
    let track = bordered_track();
    let Some(mut r) = renderer(&track, 4, RenderConfig::default()) else { return };
    let spots = [(250.0, -9.5, Class::Sand), (250.0, 9.5, Class::Grass), (20.0, -9.5, Class::Grass), (20.0, 9.5, Class::Grass)];
    let cams: Vec<Camera> = spots.iter().map(|&(s, l, _)| Camera::on_track(&track, s, l, EYE)).collect();
    let out = render(&mut r, &cams);
    for (img, (s, l, class)) in out.chunks_exact(3 * PLANE).zip(spots) {
        let got = share(img, class, CENTRE, BOTTOM);
        println!("s {s} m, {l:+} m: {:.0} % {class:?}", 100.0 * got);
        assert!(got >= 0.9, "s {s} m, {l:+} m: only {:.0} % of the bottom centre is {class:?}", 100.0 * got);
    }
}
