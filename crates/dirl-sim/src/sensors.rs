//! The SCR sensors (TORCS's Simulated Car Racing interface), with the same names, units and
//! ranges, plus `d1`, the distance to the next curve used by reward (7).
//!
//! | name | unit | range | how it is computed |
//! |---|---|---|---|
//! | `angle` | rad | [-pi, pi] | track heading at the car minus the car's heading |
//! | `trackPos` | - | 0 on the axis, +1 left edge, -1 right edge | lateral offset / (width / 2) |
//! | `speedX`, `speedY`, `speedZ` | km/h | | velocity in the car's frame (forward, left, up) |
//! | `track_0`..`track_18` | m | [0, 200], -1 off the road | range finders to the road edges, at angles measured clockwise from the car's heading (default -90..90 deg, 10 deg apart: `track_0` looks left) |
//! | `distFromStart` | m | [0, length) | distance along the centre line from the start line |
//! | `distRaced` | m | | distance along the track covered since the episode began (negative when going backwards) |
//! | `rpm` | rpm | [0, 10000] | engine speed |
//! | `gear` | - | -1..6 | current gear |
//! | `wheelSpinVel_0`..`_3` | rad/s | | wheel spin rates (front left, front right, rear left, rear right) |
//! | `damage` | - | >= 0 | number of control steps with a barrier contact |
//! | `z` | m | | height of the centre of gravity above the road surface |
//! | `d1` | m | [0, 200] | distance along the track to the start of the next curve (radius below the curve threshold, default 500 m); 0 inside a curve |

/// Number of range finders (as SCR).
pub const RANGE_FINDERS: usize = 19;
/// Range of the range finders (m).
pub const MAX_RANGE: f64 = 200.0;

/// Sensor names in the order of the sensor vector.
pub const SENSOR_NAMES: [&str; SENSOR_COUNT] = [
    "angle",
    "trackPos",
    "speedX",
    "speedY",
    "speedZ",
    "track_0",
    "track_1",
    "track_2",
    "track_3",
    "track_4",
    "track_5",
    "track_6",
    "track_7",
    "track_8",
    "track_9",
    "track_10",
    "track_11",
    "track_12",
    "track_13",
    "track_14",
    "track_15",
    "track_16",
    "track_17",
    "track_18",
    "distFromStart",
    "distRaced",
    "rpm",
    "gear",
    "wheelSpinVel_0",
    "wheelSpinVel_1",
    "wheelSpinVel_2",
    "wheelSpinVel_3",
    "damage",
    "z",
    "d1",
];
pub const SENSOR_COUNT: usize = 35;

/// The default range-finder angles (deg): -90..90, 10 degrees apart.
pub fn default_range_finder_angles() -> Vec<f64> {
    (0..RANGE_FINDERS).map(|i| -90.0 + 10.0 * i as f64).collect()
}

/// One car's sensors.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Sensors {
    pub angle: f64,
    pub track_pos: f64,
    pub speed_x: f64,
    pub speed_y: f64,
    pub speed_z: f64,
    pub track: [f64; RANGE_FINDERS],
    pub dist_from_start: f64,
    pub dist_raced: f64,
    pub rpm: f64,
    pub gear: f64,
    pub wheel_spin: [f64; 4],
    pub damage: f64,
    pub z: f64,
    pub d1: f64,
}

impl Sensors {
    /// Writes the sensor vector (in [`SENSOR_NAMES`] order) into `out`.
    pub fn write(&self, out: &mut [f32]) {
        debug_assert_eq!(out.len(), SENSOR_COUNT);
        out[0] = self.angle as f32;
        out[1] = self.track_pos as f32;
        out[2] = self.speed_x as f32;
        out[3] = self.speed_y as f32;
        out[4] = self.speed_z as f32;
        for (o, t) in out[5..5 + RANGE_FINDERS].iter_mut().zip(&self.track) {
            *o = *t as f32;
        }
        out[24] = self.dist_from_start as f32;
        out[25] = self.dist_raced as f32;
        out[26] = self.rpm as f32;
        out[27] = self.gear as f32;
        for (o, w) in out[28..32].iter_mut().zip(&self.wheel_spin) {
            *o = *w as f32;
        }
        out[32] = self.damage as f32;
        out[33] = self.z as f32;
        out[34] = self.d1 as f32;
    }
}

/// Wraps an angle into [-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut a = a.rem_euclid(two_pi);
    if a > std::f64::consts::PI {
        a -= two_pi;
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_match_the_vector() {
        assert_eq!(SENSOR_NAMES.len(), SENSOR_COUNT);
        let s = Sensors { d1: 42.0, angle: 0.5, ..Default::default() };
        let mut out = [0.0f32; SENSOR_COUNT];
        s.write(&mut out);
        assert_eq!(out[SENSOR_NAMES.iter().position(|n| *n == "d1").unwrap()], 42.0);
        assert_eq!(out[SENSOR_NAMES.iter().position(|n| *n == "angle").unwrap()], 0.5);
    }

    #[test]
    fn wrap_angle_wraps() {
        assert!((wrap_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap_angle(-0.5) + 0.5).abs() < 1e-12);
    }
}
