//! Helpers shared by the renderer's integration tests: a renderer that skips outside CI when
//! the machine has no graphics adapter, rendering into a fresh buffer, small test tracks, and
//! the real TORCS track files of `../shared/tracks`.
#![allow(dead_code)]

use std::path::PathBuf;

use dirl_render::{BatchRenderer, Camera, RenderConfig, RenderError};
use dirl_sim::Track;

/// Whether the tests run under CI (`CI=true` or `CI=1`): there, a missing adapter or track
/// file fails instead of skipping.
pub fn in_ci() -> bool {
    std::env::var("CI").map(|v| v == "true" || v == "1").unwrap_or(false)
}

/// A renderer, or None (after printing why) where there is no adapter outside CI.
pub fn renderer(track: &Track, max_views: usize, cfg: RenderConfig) -> Option<BatchRenderer> {
    match BatchRenderer::new(track, max_views, cfg) {
        Ok(r) => Some(r),
        Err(e @ RenderError::NoAdapter { .. }) => {
            if in_ci() {
                panic!("CI=true and no graphics adapter: {e}");
            }
            println!("SKIP: {e}");
            None
        }
        Err(e) => panic!("BatchRenderer::new failed: {e}"),
    }
}

/// Renders `cams` into a new buffer (`cams.len()` channel-first RGB images).
pub fn render(r: &mut BatchRenderer, cams: &[Camera]) -> Vec<u8> {
    let mut out = vec![0u8; cams.len() * r.image_bytes()];
    r.render(cams, &mut out).unwrap();
    out
}

/// A 12 m wide test track: 100 m straight, a 90 degree curve of 40 m radius (`dir`: `"lft"`
/// or `"rgt"`; tight enough for kerbs on its inside and sand on its outside), 150 m straight.
/// 5 m of run-off each side, walls.
pub fn curve_track(dir: &str) -> Track {
    track_of(
        &format!("test-{dir}"),
        &format!(
            r#"<section name="a"><attstr name="type" val="str"/><attnum name="lg" unit="m" val="100"/></section>
      <section name="b"><attstr name="type" val="{dir}"/><attnum name="radius" unit="m" val="40"/><attnum name="arc" unit="deg" val="90"/></section>
      <section name="c"><attstr name="type" val="str"/><attnum name="lg" unit="m" val="150"/></section>"#
        ),
    )
}

/// The same cross-section as [`curve_track`] along one flat 500 m straight heading along +x.
pub fn straight_track() -> Track {
    track_of(
        "test-straight",
        r#"<section name="a"><attstr name="type" val="str"/><attnum name="lg" unit="m" val="500"/></section>"#,
    )
}

fn track_of(name: &str, segments: &str) -> Track {
    let xml = format!(
        r#"<?xml version="1.0" encoding="UTF-8"?>
<params name="test" type="param" mode="mw">
  <section name="Header"><attstr name="name" val="{name}"/><attstr name="category" val="road"/></section>
  <section name="Main Track">
    <attnum name="width" unit="m" val="12"/>
    <attnum name="profil steps length" unit="m" val="10"/>
    <section name="Left Side"><attnum name="width" unit="m" val="5"/></section>
    <section name="Right Side"><attnum name="width" unit="m" val="5"/></section>
    <section name="Left Barrier"><attstr name="style" val="wall"/></section>
    <section name="Right Barrier"><attstr name="style" val="wall"/></section>
    <section name="Track Segments">
      {segments}
    </section>
  </section>
</params>"#
    );
    Track::from_xml(&xml, name).unwrap()
}

/// A real TORCS track file: `$DIRL_SHARED_TRACKS`, `../shared/tracks` beside the checkout, or
/// an installed torcs-data. None (after printing why) when absent outside CI; under CI a
/// missing file is a failure, never a skip. The files are test data, never copied into the
/// repository.
pub fn shared_track(name: &str) -> Option<Track> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let mut candidates = Vec::new();
    if let Ok(d) = std::env::var("DIRL_SHARED_TRACKS") {
        candidates.push(PathBuf::from(d).join(format!("{name}.xml")));
    }
    candidates.push(root.join("../shared/tracks").join(format!("{name}.xml")));
    for cat in ["road", "oval", "dirt"] {
        candidates.push(PathBuf::from(format!("/usr/share/games/torcs/tracks/{cat}/{name}/{name}.xml")));
    }
    if let Some(p) = candidates.into_iter().find(|p| p.is_file()) {
        return Some(Track::load_file(&p).unwrap());
    }
    if in_ci() {
        panic!("track file {name}.xml not found in ../shared/tracks, $DIRL_SHARED_TRACKS or torcs-data (CI must not skip)");
    }
    println!("SKIP: track file {name}.xml not found (../shared/tracks, $DIRL_SHARED_TRACKS, torcs-data)");
    None
}
