//! Prints a track's segments: `cargo run --release --example track_info -- <track>`.
fn main() {
    let name = std::env::args().nth(1).unwrap_or_else(|| "dirl-speedway".into());
    let t = dirl_sim::Track::load(&name).unwrap_or_else(|e| panic!("{e}"));
    println!("{}: length {:.2} m, width {} m, closure gap {:.3} m", t.name, t.length(), t.width(), t.closure_gap());
    for s in &t.geometry.segments {
        println!(
            "{:>8.1} {:>7.1} m  {:>4} r={:<8.1} z {:.1}->{:.1}  bank {:.1}->{:.1} deg  {}",
            s.s0,
            s.length,
            match s.turn as i32 { 1 => "lft", -1 => "rgt", _ => "str" },
            s.radius,
            (s.z_left[0] + s.z_right[0]) / 2.0,
            (s.z_left[1] + s.z_right[1]) / 2.0,
            ((s.z_left[0] - s.z_right[0]) / t.width()).atan().to_degrees(),
            ((s.z_left[1] - s.z_right[1]) / t.width()).atan().to_degrees(),
            s.name
        );
    }
}
