//! Real TORCS tracks load with TORCS's lengths and close on themselves; built-in tracks too.

mod common;

use dirl_sim::track::{list_tracks, Track, BUILTIN_TRACKS};

#[test]
fn shared_torcs_tracks_have_torcs_lengths_and_close() {
    for &(name, _, want) in common::SHARED_TRACKS {
        let Some(path) = common::shared_track(name) else { continue };
        let t = Track::load_file(&path).unwrap();
        assert!((t.length() - want).abs() < 0.5, "{name}: length {} m, TORCS says {want} m", t.length());
        assert!(t.closure_gap() < 0.5, "{name}: closure gap {} m", t.closure_gap());
    }
}

#[test]
fn g_track_1_has_its_width_and_name() {
    let Some(path) = common::shared_track("g-track-1") else { return };
    let t = Track::load_file(&path).unwrap();
    assert_eq!(t.name, "CG Speedway number 1");
    assert_eq!(t.width(), 15.0);
}

#[test]
fn builtin_tracks_close_and_are_listed() {
    let names = list_tracks();
    for &name in BUILTIN_TRACKS {
        assert!(names.iter().any(|n| n == name));
        let t = Track::load(name).unwrap();
        assert!(t.closure_gap() < 0.05, "{name}: closure gap {}", t.closure_gap());
        assert!(t.length() > 1000.0);
    }
}

#[test]
fn locate_inverts_the_centre_line() {
    let t = Track::load("dirl-technical").unwrap();
    let mut hint = None;
    for i in 0..2000 {
        let s = i as f64 * t.length() / 2000.0;
        let p = t.pose_at(s);
        let off = 3.0 * ((i as f64) * 0.1).sin();
        let (x, y) = (p.x - off * p.heading.sin(), p.y + off * p.heading.cos());
        let loc = t.locate(x, y, p.z, hint);
        hint = Some(loc.station);
        let ds = (loc.s - s + t.length() / 2.0).rem_euclid(t.length()) - t.length() / 2.0;
        assert!(ds.abs() < 0.05, "s {s}: located at {}", loc.s);
        assert!((loc.lateral - off).abs() < 0.05, "s {s}: lateral {} want {off}", loc.lateral);
    }
}

#[test]
fn d1_is_zero_in_curves_and_capped() {
    let t = Track::load("dirl-speedway").unwrap();
    let g = &t.geometry;
    for seg in &g.segments {
        let mid = seg.s0 + seg.length / 2.0;
        let d1 = t.d1(mid);
        if seg.turn != 0.0 && seg.radius < 500.0 {
            assert_eq!(d1, 0.0, "{}", seg.name);
        } else {
            assert!(d1 > 0.0 && d1 <= 200.0, "{}: {d1}", seg.name);
        }
    }
    // On the 300 m start straight, 250 m before turn 1: capped.
    assert_eq!(t.d1(50.0), 200.0);
    assert!((t.d1(250.0) - 50.0).abs() < 1e-6);
}

#[test]
fn range_finders_see_the_edges() {
    let t = Track::load("dirl-speedway").unwrap();
    // On the start straight, on the axis, looking along the track: 90 degrees left/right
    // read half the width; straight ahead reads the distance to where the curve cuts it.
    let p = t.pose_at(20.0);
    let dirs = [p.heading + std::f64::consts::FRAC_PI_2, p.heading - std::f64::consts::FRAC_PI_2, p.heading];
    let mut out = [0.0; 3];
    t.range_finders(p.x, p.y, p.s, &dirs, 200.0, &mut out);
    assert!((out[0] - 7.5).abs() < 1e-6 && (out[1] - 7.5).abs() < 1e-6, "{out:?}");
    assert!(out[2] > 100.0, "{out:?}");
}

#[test]
fn bad_names_and_files_are_errors() {
    let e = Track::load("no-such-track").unwrap_err().to_string();
    assert!(e.contains("no-such-track") && e.contains("dirl-speedway"), "{e}");
    let e = Track::load("/nonexistent/x.xml").unwrap_err().to_string();
    assert!(e.contains("cannot read"), "{e}");
    let e = Track::load("/tmp").unwrap_err().to_string();
    assert!(e.contains("directory"), "{e}");
}
