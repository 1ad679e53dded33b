//! Drives the expert around a track and prints the lap: `cargo run --release --example
//! expert_lap -- <track name or path> [laps]`.

use std::sync::Arc;

use dirl_sim::env::{Env, EnvConfig};
use dirl_sim::track::Track;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let name = args.get(1).map(String::as_str).unwrap_or("dirl-speedway");
    let laps: u32 = args.get(2).and_then(|a| a.parse().ok()).unwrap_or(1);
    let track = Track::load(name).unwrap_or_else(|e| panic!("{e}"));
    let length = track.length();
    let mut cfg = EnvConfig::new(track);
    cfg.max_steps = 100_000;
    let mut env = Env::new(Arc::new(cfg), 0);
    let (mut top, mut steps, mut max_lat) = (0.0f64, 0u64, 0.0f64);
    let t0 = std::time::Instant::now();
    loop {
        let a = env.expert_action();
        let o = env.step(a);
        steps += 1;
        let s = env.sensors();
        top = top.max(s.speed_x);
        max_lat = max_lat.max(s.track_pos.abs());
        if std::env::var("DIRL_TRACE").is_ok() && steps % 10 == 0 {
            let c = env.chassis();
            let l = env.location();
            eprintln!("{steps} s={:.1} lat={:.2} v={:.1} a={:?} z={:.2} up={:.2} angle={:.3} d1={:.0}", l.s, l.lateral, s.speed_x, a, c.position.z, (c.rotation * glam::Vec3::Z).z, s.angle, s.d1);
        }
        if o.terminated || o.truncated {
            let i = env.info();
            println!("episode ended at step {steps}: {:?} dist {:.1} m trackPos {:.2} speed {:.1}", i, i.dist_raced, s.track_pos, s.speed_x);
            break;
        }
        if env.info().lap >= laps {
            break;
        }
    }
    let i = env.info();
    let time = steps as f64 * 0.02;
    println!(
        "{name}: {} lap(s) of {length:.1} m, last lap {:.2} s, average {:.1} km/h, top {:.1} km/h, max |trackPos| {:.2}, {:.0} steps/s",
        i.lap,
        i.lap_time,
        i.dist_raced / time * 3.6,
        top,
        max_lat,
        steps as f64 / t0.elapsed().as_secs_f64()
    );
}
