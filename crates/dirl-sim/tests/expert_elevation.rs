//! Elevation as TORCS builds it, and the car and the expert over it: a segment without a `grade`
//! keeps the last one given (e-track-2 no longer drops 11 m in its last 50 m); the expert brakes
//! at the load the road leaves on the tyres and before a crest it would fly over, not in the air
//! (ole-road-1's hills, dirt-2's jumps); a hard landing does not sink the car through the road.
//! The expert lapping every torcs-data track is tests/test_expert_torcs.py.

use std::path::Path;
use std::sync::Arc;

use dirl_sim::env::{Env, EnvConfig};
use dirl_sim::car::CarSpec;
use dirl_sim::expert::{ExpertParams, ExpertPlan};
use dirl_sim::physics::{CarWorld, Placement, TrackShapes, WheelControls};
use dirl_sim::track::Track;

/// A TORCS track file of `segments` on a 12 m wide road.
fn track_xml(segments: &str) -> String {
    format!(
        r#"<?xml version="1.0"?>
<params name="t"><section name="Header"><attstr name="name" val="t"/></section>
<section name="Main Track"><attnum name="width" unit="m" val="12"/>
<section name="Track Segments">{segments}</section></section></params>"#
    )
}

fn straight(name: &str, length: f64, extra: &str) -> String {
    format!(r#"<section name="{name}"><attstr name="type" val="str"/><attnum name="lg" unit="m" val="{length}"/>{extra}</section>"#)
}

fn left_half_circle(name: &str, radius: f64) -> String {
    format!(
        r#"<section name="{name}"><attstr name="type" val="lft"/><attnum name="radius" unit="m" val="{radius}"/><attnum name="arc" unit="deg" val="180"/></section>"#
    )
}

#[test]
fn a_segment_without_a_grade_climbs_at_the_last_grade_given_as_in_torcs() {
    // TORCS's loader keeps `grade` from one segment to the next (track4.cpp reads it with the
    // last value as default); a `z end` sets its own segment's end height, not the grade.
    let segs = [
        straight("a", 100.0, r#"<attnum name="grade" unit="%" val="4"/><attnum name="profil steps length" val="1"/>"#),
        straight("b", 100.0, ""),
        straight("c", 100.0, r#"<attnum name="z end" unit="m" val="0"/>"#),
        straight("d", 100.0, ""),
    ]
    .concat();
    let t = Track::from_xml(&track_xml(&segs), "grade.xml").unwrap();
    let z = |s: f64| t.pose_at(s).z;
    assert!((z(100.0) - 4.0).abs() < 1e-9, "{}", z(100.0));
    assert!((z(199.999) - 8.0).abs() < 1e-3, "segment b keeps a's grade: {}", z(199.999));
    assert!(z(299.999).abs() < 1e-3, "z end: {}", z(299.999));
    assert!((z(350.0) - 2.0).abs() < 1e-9, "segment d climbs at a's grade again: {}", z(350.0));
}

#[test]
fn e_track_2_comes_down_to_its_start_line_gently() {
    let path = Path::new("/usr/share/games/torcs/tracks/road/e-track-2/e-track-2.xml");
    if !path.is_file() {
        if std::env::var("CI").is_ok_and(|v| v == "true" || v == "1") {
            panic!("{} not found: install torcs-data (CI must not skip)", path.display());
        }
        eprintln!("SKIP: torcs-data is not installed ({} not found)", path.display());
        return;
    }
    let t = Track::load_file(path).unwrap();
    // Without the grade carried over, its last segments were level at 11 m and its pit entry
    // fell to the line's 0 m in 50 m (33 % at the steepest): a cliff the car flew off.
    let n = t.length().floor() as usize;
    let steepest = (0..n).map(|i| (t.pose_at(i as f64 + 1.0).z - t.pose_at(i as f64).z).abs()).fold(0.0, f64::max);
    assert!(steepest < 0.2, "steepest metre of e-track-2: {:.0} %", 100.0 * steepest);
    assert!(t.pose_at(t.length() - 60.0).z < 2.0, "height 60 m before the line: {}", t.pose_at(t.length() - 60.0).z);
}

/// An oval of two 400 m straights and two half circles of radius 30 m; `hump` (m high, or 0)
/// lies 300 m down the first straight, 70 m before the first curve.
fn oval_with_hump(hump: f64) -> Track {
    let first = if hump > 0.0 {
        let z = |h: f64| format!(r#"<attnum name="z end" unit="m" val="{h}"/><attnum name="profil end tangent" val="0"/>"#);
        [straight("a", 300.0, ""), straight("up", 15.0, &z(hump)), straight("down", 15.0, &z(0.0)), straight("b", 70.0, "")].concat()
    } else {
        straight("a", 400.0, "")
    };
    let segs = [first, left_half_circle("c1", 30.0), straight("back", 400.0, ""), left_half_circle("c2", 30.0)].concat();
    Track::from_xml(&track_xml(&segs), "hump.xml").unwrap()
}

#[test]
fn on_a_level_track_the_plan_brakes_at_brake_decel() {
    let t = oval_with_hump(0.0);
    let p = ExpertParams::default();
    let plan = ExpertPlan::new(&t, p);
    // The plan as it is without elevation: curve speeds, then braking at brake_decel.
    let st = t.stations();
    let n = st.len();
    let ds = t.station_spacing();
    let mut v: Vec<f64> = (0..n)
        .map(|i| {
            let k = (0..7).map(|j| st[(i + n + j - 3) % n].curvature.abs()).fold(0.0, f64::max);
            if k > 1e-9 { (p.lateral_accel / k).sqrt().min(p.max_speed) } else { p.max_speed }
        })
        .collect();
    for _ in 0..2 {
        for k in (0..n).rev() {
            let next = v[(k + 1) % n];
            v[k] = v[k].min((next * next + 2.0 * p.brake_decel * ds).sqrt());
        }
    }
    for i in 0..n {
        let want = v[i].min(v[(i + 1) % n]);
        assert_eq!(plan.allowed_speed((i as f64 + 0.5) * ds), want, "station {i}");
    }
}

#[test]
fn the_expert_brakes_before_a_crest_it_would_fly_over() {
    let (level, humped) = (oval_with_hump(0.0), oval_with_hump(2.5));
    let (p_level, p_hump) = (ExpertPlan::new(&level, ExpertParams::default()), ExpertPlan::new(&humped, ExpertParams::default()));
    // Over the hump (300-330 m, its crest from about 307 m) the car leaves the ground at any
    // speed it drives here and cannot brake until it lands, beyond the hump and into the
    // braking for the curve at 400 m: it must take off slow enough for where it comes down.
    let slowest = |p: &ExpertPlan| (300..=322).map(|s| p.allowed_speed(s as f64)).fold(f64::INFINITY, f64::min);
    let (level_min, hump_min) = (slowest(&p_level), slowest(&p_hump));
    assert!(hump_min < level_min - 5.0, "allowed over the hump: {hump_min:.1} m/s, level {level_min:.1} m/s");
    // Braking starts earlier, and away from the hump the plans are the same.
    assert!(p_hump.allowed_speed(280.0) < p_level.allowed_speed(280.0));
    for s in [450.0, 600.0, 700.0] {
        assert_eq!(p_hump.allowed_speed(s), p_level.allowed_speed(s), "at {s} m");
    }
    // And it laps the humped oval (at rest from the line), as it laps the level one.
    for track in [level, humped] {
        let mut cfg = EnvConfig::new(track);
        cfg.max_steps = 5_000;
        let mut env = Env::new(Arc::new(cfg), 0);
        while env.info().lap < 1 {
            let o = env.step(env.expert_action());
            assert!(!o.terminated && !o.truncated, "the expert's episode ended: {:?}", env.info());
        }
    }
}

#[test]
fn a_car_dropped_from_height_lands_on_the_road_and_stays_on_it() {
    // A landing hard enough to compress the springs past their travel (as off dirt-2's jumps)
    // must not let the car sink through the road: its wheels' rays start above the springs.
    let track = oval_with_hump(0.0);
    let shapes = TrackShapes::build(&track);
    let car = CarSpec::default();
    let dt = 0.005;
    // With rays starting at the springs' tops, the car dropped from 10 m (landing at 14 m/s)
    // sank through the road.
    for (drop, pitch) in [(4.0, 0.0), (10.0, 0.0), (6.0, 0.2), (6.0, -0.2)] {
        let p = track.pose_at(100.0);
        let placement = Placement { position: [p.x, p.y, p.z + car.cog_height + drop], yaw: p.heading, roll: 0.0, pitch, speed: 0.0 };
        let mut world = CarWorld::new(&shapes, &car, &placement, dt);
        let grip = [car.tyre_mu; 4];
        let mut lowest = f64::INFINITY;
        for _ in 0..(3.0 / dt) as usize {
            world.step(&car, &WheelControls { grip, ..Default::default() });
            lowest = lowest.min(world.chassis().position.z as f64 - p.z);
        }
        let rest = world.chassis().position.z as f64 - p.z;
        assert!(world.wheels_in_contact().iter().all(|&c| c), "dropped from {drop} m: a wheel is off the road");
        assert!((rest - car.cog_height).abs() < 0.05, "dropped from {drop} m, it settles with its centre of gravity {rest:.2} m above the road");
        assert!(lowest > -0.45, "dropped from {drop} m, its centre of gravity sank to {lowest:.2} m below the road");
    }
}
