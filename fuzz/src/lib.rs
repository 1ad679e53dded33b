//! What the fuzz targets do with a track that parsed: every query the simulator makes of a
//! track, with the invariants that must hold for any track that loads (no panic, finite
//! answers), and optionally the collision meshes, expert plan and a few physics steps.

use dirl_sim::env::{Env, EnvConfig};
use dirl_sim::sensors::MAX_RANGE;
use dirl_sim::track::{D1_CAP, Track};
use std::sync::Arc;

/// Tracks longer than this skip the (slow) physics part: the fuzzer should spend its time on
/// many inputs, not on one long mesh.
pub const PHYSICS_MAX_LENGTH: f64 = 20_000.0;

/// Queries the track at a few places; panics (a fuzz finding) if an answer is not finite.
pub fn exercise(track: &Track) {
    let len = track.length();
    assert!(len.is_finite() && len > 0.0, "length {len}");
    assert!(track.width().is_finite());
    assert!(!track.stations().is_empty());
    let dirs: Vec<f64> = (0..19).map(|i| (i as f64 - 9.0) * 0.17).collect();
    let mut out = vec![0.0; dirs.len()];
    let mut hint = None;
    for k in 0..8 {
        let s = len * k as f64 / 8.0;
        let p = track.pose_at(s);
        assert!(p.x.is_finite() && p.y.is_finite() && p.z.is_finite(), "pose at {s}: {p:?}");
        assert!(p.heading.is_finite() && p.bank.is_finite() && p.curvature.is_finite(), "pose at {s}: {p:?}");
        let d1 = track.d1(s);
        assert!((0.0..=D1_CAP).contains(&d1), "d1({s}) = {d1}");
        // A point beside the centre line, located with and without a hint.
        let (x, y) = (p.x - 2.0 * p.heading.sin(), p.y + 2.0 * p.heading.cos());
        let loc = track.locate(x, y, p.z, hint);
        assert!(loc.s.is_finite() && loc.lateral.is_finite() && loc.z.is_finite(), "{loc:?}");
        hint = Some(loc.station);
        let _ = track.locate(x, y, p.z, None);
        track.range_finders(x, y, loc.s, &dirs, MAX_RANGE, &mut out);
        assert!(out.iter().all(|&r| (0.0..=MAX_RANGE).contains(&r)), "range finders {out:?}");
    }
    // Far away and non-finite points must not panic either.
    let _ = track.locate(1e7, -1e7, 0.0, None);
    let _ = track.d1(f64::MAX);
    let _ = track.centerline(1.0);
}

/// Builds what an env builds from a track (collision meshes, the expert's speed plan, one car)
/// and drives a few steps with the expert.
pub fn exercise_env(track: Track) {
    if track.length() > PHYSICS_MAX_LENGTH {
        return;
    }
    let cfg = Arc::new(EnvConfig::new(track));
    let mut env = Env::new(cfg, 0);
    for _ in 0..3 {
        let a = env.expert_action();
        let _ = env.step(a);
    }
}
