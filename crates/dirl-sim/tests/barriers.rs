//! Barriers and `wall` borders stand where the track file puts them, as TORCS builds them:
//! the barrier at road edge + border width + side width, a `wall` border a wall at the road
//! edge; the range finders still measure to the road edges.

mod common;

use std::sync::Arc;

use dirl_sim::env::{Env, EnvConfig};
use dirl_sim::physics::{barrier_offsets, border_walls, BorderWall};
use dirl_sim::track::Track;

/// A closed oval, 10 m wide: a 400 m straight (`first`, where the car starts), a half
/// circle, a 400 m straight, a half circle. `main` goes into the main track, `first` into
/// the first segment.
fn oval(main: &str, first: &str) -> Track {
    let xml = format!(
        r#"<?xml version="1.0"?>
<params name="oval"><section name="Header"><attstr name="name" val="oval"/></section>
<section name="Main Track"><attnum name="width" unit="m" val="10"/>{main}
<section name="Track Segments">
<section name="a"><attstr name="type" val="str"/><attnum name="lg" unit="m" val="400"/>{first}</section>
<section name="b"><attstr name="type" val="lft"/><attnum name="radius" unit="m" val="100"/><attnum name="arc" unit="deg" val="180"/></section>
<section name="c"><attstr name="type" val="str"/><attnum name="lg" unit="m" val="400"/></section>
<section name="d"><attstr name="type" val="lft"/><attnum name="radius" unit="m" val="100"/><attnum name="arc" unit="deg" val="180"/></section>
</section></section></params>"#
    );
    Track::from_xml(&xml, "oval.xml").unwrap()
}

fn side(which: &str, width: f64) -> String {
    format!(r#"<section name="{which} Side"><attnum name="width" val="{width}"/></section>"#)
}

fn border(which: &str, style: &str, width: f64, height: f64) -> String {
    format!(
        r#"<section name="{which} Border"><attstr name="style" val="{style}"/><attnum name="width" val="{width}"/>
           <attnum name="height" val="{height}"/></section>"#
    )
}

#[test]
fn the_barrier_stands_beyond_the_border_and_the_side() {
    let main = format!("{}{}{}", side("Left", 4.0), border("Left", "curb", 1.5, 0.0), side("Right", 3.0));
    let t = oval(&main, "");
    for p in t.stations() {
        let (l, r) = barrier_offsets(&t, p);
        assert!((l - (5.0 + 1.5 + 4.0)).abs() < 1e-9, "left barrier at {l} m at s = {}", p.s);
        assert!((r + (5.0 + 3.0)).abs() < 1e-9, "right barrier at {r} m at s = {}", p.s);
        assert_eq!(border_walls(&t, p), (None, None), "a kerb is no wall");
    }
    // No side and no border: the barrier stands at the road edge, as in TORCS.
    let t = oval("", "");
    let (l, r) = barrier_offsets(&t, &t.pose_at(100.0));
    assert_eq!((l, r), (5.0, -5.0));
}

#[test]
fn a_side_that_gives_only_width_widens_from_the_previous_end_as_in_torcs() {
    // Segment a: sides 2 m (the main track's); b (the curve) says width 6: TORCS starts it
    // where a ended (2 m) and ends it at 6 m.
    let xml = |b_side: &str| {
        format!(
            r#"<params name="t"><section name="Main Track"><attnum name="width" val="10"/>{}
            <section name="Track Segments">
            <section name="a"><attstr name="type" val="str"/><attnum name="lg" val="100"/></section>
            <section name="b"><attstr name="type" val="str"/><attnum name="lg" val="100"/>{b_side}</section>
            <section name="c"><attstr name="type" val="str"/><attnum name="lg" val="100"/></section>
            </section></section></params>"#,
            side("Left", 2.0)
        )
    };
    let t = Track::from_xml(&xml(&side("Left", 6.0)), "t.xml").unwrap();
    let at = |s: f64| t.pose_at(s).left_side;
    assert!((at(50.0) - 2.0).abs() < 1e-9);
    assert!((at(101.0) - 2.04).abs() < 1e-6, "{}", at(101.0));
    assert!((at(150.0) - 4.0).abs() < 1e-9, "{}", at(150.0));
    assert!((at(250.0) - 6.0).abs() < 1e-9, "the next segment keeps the end width");
    // `start width` sets the start.
    let b = r#"<section name="Left Side"><attnum name="start width" val="6"/><attnum name="width" val="6"/></section>"#;
    let t = Track::from_xml(&xml(b), "t.xml").unwrap();
    assert!((t.pose_at(101.0).left_side - 6.0).abs() < 1e-9);
}

/// The car starts on the line at 60 km/h and steers left until its episode ends; returns
/// the info flags (crashed, off_track) and the lateral offset at the end.
fn steer_into_the_left_side(track: Track) -> (bool, bool, f64) {
    let mut cfg = EnvConfig::new(track);
    cfg.start_speed_kmh = 60.0;
    let mut env = Env::new(Arc::new(cfg), 0);
    for _ in 0..500 {
        let o = env.step([0.15, 0.3, 0.0]);
        if o.terminated || o.truncated {
            let i = env.info();
            return (i.crashed, i.off_track, env.location().lateral);
        }
    }
    panic!("the episode did not end within 10 s");
}

#[test]
fn a_wall_border_stops_the_car_at_the_road_edge_and_a_flat_one_does_not() {
    let wall = oval(&format!("{}{}", side("Left", 8.0), border("Left", "wall", 0.5, 1.0)), "");
    let (crashed, off_track, lateral) = steer_into_the_left_side(wall);
    assert!(crashed && !off_track, "crashed {crashed}, off the road {off_track}");
    // The car's body (0.97 m from its centre to a side, 2.46 m to a corner) touches the wall
    // at the edge, 5 m from the axis.
    assert!((2.5..4.1).contains(&lateral), "stopped {lateral:.2} m left of the axis");

    let plan = oval(&format!("{}{}", side("Left", 8.0), border("Left", "plan", 0.5, 1.0)), "");
    let (crashed, off_track, lateral) = steer_into_the_left_side(plan);
    assert!(!crashed && off_track, "crashed {crashed}, off the road {off_track}");
    assert!(lateral > 5.0, "{lateral}");
}

#[test]
fn a_barrier_at_the_road_edge_stops_the_car_there() {
    // No side, no border: TORCS's barrier stands at the road edge (dirl used to put it 5 m out).
    let (crashed, off_track, lateral) = steer_into_the_left_side(oval("", ""));
    assert!(crashed && !off_track, "crashed {crashed}, off the road {off_track}");
    assert!((2.5..4.1).contains(&lateral), "{lateral}");
}

#[test]
fn a_wall_borders_style_carries_over_and_its_height_does_not() {
    // The main track has a flat border; the first straight makes it a 2 m wall.
    let main = format!("{}{}", side("Left", 8.0), border("Left", "plan", 0.5, 0.0));
    assert_eq!(border_walls(&oval(&main, ""), &oval(&main, "").pose_at(200.0)), (None, None));
    let t = oval(&main, &border("Left", "wall", 0.5, 2.0));
    assert_eq!(border_walls(&t, &t.pose_at(200.0)), (Some(BorderWall { lateral: 5.0, height: 2.0 }), None));
    // The style carries over to the curve (and its height does not: the default then).
    let curve = border_walls(&t, &t.pose_at(500.0)).0.unwrap();
    assert_eq!(curve, BorderWall { lateral: 5.0, height: dirl_sim::track::DEFAULT_WALL_BORDER_HEIGHT });
}

#[test]
fn the_range_finders_measure_to_the_road_edges_not_to_borders_sides_or_barriers() {
    // As TORCS's SCR server, whose track sensors stop at the main segment's width.
    let bare = oval("", "");
    let main = format!(
        "{}{}{}{}",
        side("Left", 12.0),
        border("Left", "wall", 1.0, 1.0),
        side("Right", 3.0),
        border("Right", "curb", 2.0, 0.1)
    );
    let dressed = oval(&main, "");
    let dirs: Vec<f64> = (0..19).map(|k| (k as f64 * 10.0 - 90.0).to_radians()).collect();
    for s in [50.0, 390.0, 520.0, 1100.0] {
        let p = bare.pose_at(s);
        let (x, y) = (p.x - 1.5 * p.heading.sin(), p.y + 1.5 * p.heading.cos());
        let (mut a, mut b) = (vec![0.0; 19], vec![0.0; 19]);
        bare.range_finders(x, y, s, &dirs.iter().map(|d| d + p.heading).collect::<Vec<_>>(), 200.0, &mut a);
        dressed.range_finders(x, y, s, &dirs.iter().map(|d| d + p.heading).collect::<Vec<_>>(), 200.0, &mut b);
        assert_eq!(a, b, "at s = {s}");
        // Straight to the left: the road edge 3.5 m away (not the wall border's far side or
        // the barrier 18.5 m away).
        assert!((a[18] - 3.5).abs() < 0.05, "{}", a[18]);
    }
}

#[test]
fn torcs_data_speedway_walls_stand_at_the_road_edge() {
    // b-speedway: no right side and no right border, so TORCS's right barrier (a wall)
    // stands at the road edge; on the left a 1 m border and a side up to 15 m wide.
    let Some(path) = common::shared_track("b-speedway") else { return };
    let t = Track::load_file(&path).unwrap();
    let half = t.width() / 2.0;
    let mut widest = 0.0f64;
    for p in t.stations() {
        let (l, r) = barrier_offsets(&t, p);
        assert!((r + half).abs() < 1e-9, "right barrier {r} m at s = {}", p.s);
        assert!(l >= half + 1.0 - 1e-9, "left barrier {l} m at s = {}", p.s);
        widest = widest.max(l - half);
    }
    assert!((widest - 16.0).abs() < 1e-6, "widest left run-off {widest} m");
}

#[test]
fn torcs_data_pit_walls_stop_cars_at_the_road_edge() {
    // michigan's pit straight: a `wall` border 1 m high at the left road edge.
    let Some(path) = common::shared_track("michigan") else { return };
    let t = Track::load_file(&path).unwrap();
    let walls: Vec<_> = t.stations().iter().filter_map(|p| border_walls(&t, p).0).collect();
    assert!(walls.len() > 300, "{} stations with a pit wall", walls.len());
    assert!(walls.iter().all(|w| w.lateral == t.width() / 2.0 && w.height == 1.0), "{:?}", &walls[..3]);
}

#[test]
fn torcs_data_version_3_sides_come_from_their_attributes() {
    // a-speedway (a version 3 file): `rside width` 3 m, `lside width` 15 m narrowing to 6 m
    // and back by `lside end width`; dirl used to read neither (5 m run-offs).
    let Some(path) = common::shared_track("a-speedway") else { return };
    let t = Track::load_file(&path).unwrap();
    let half = t.width() / 2.0;
    let (mut narrowest, mut widest) = (f64::INFINITY, 0.0f64);
    for p in t.stations() {
        let (l, r) = barrier_offsets(&t, p);
        assert!((r + half + 3.0).abs() < 1e-9, "right barrier {r} m at s = {}", p.s);
        narrowest = narrowest.min(l - half);
        widest = widest.max(l - half);
    }
    assert!((narrowest - 6.0).abs() < 1e-6 && (widest - 15.0).abs() < 1e-6, "left run-off {narrowest}..{widest} m");
}
