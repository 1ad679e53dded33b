//! The DIRL paper's rewards, computed per step from the sensors.
//!
//! With `Vx` = speedX (km/h), `theta` = angle, `p` = trackPos and `fail` = the step ended the
//! episode by a barrier contact, by leaving the road or by a stall (no progress for
//! `EnvConfig::stall_time`):
//!
//! **eq6** (the usual TORCS reward):
//! `r = Vx cos(theta) - Vx |sin(theta)| - Vx |p| + C [fail]`, C = -200.
//!
//! **eq6-limit50**: the same with the longitudinal speed term limited to `limit` = 50 km/h:
//! `r = min(Vx, limit) cos(theta) - Vx |sin(theta)| - Vx |p| + C [fail]`.
//!
//! **eq7** (curve-aware, "human-like"): switches `I1 = [d1 <= d_curve]` (in a curve) and
//! `I2 = [d1 <= d_approach]` (a curve is near), d_curve = 10 m, d_approach = 50 m, and a target
//! speed for each zone: `alpha` = 50 km/h in curves, `beta` = 200 km/h on straights, and in
//! the approach zone a target that falls linearly from `beta` at `d_approach` to `alpha` at
//! `d_curve`: `v_ramp = alpha + (beta - alpha) (d1 - d_curve) / (d_approach - d_curve)`.
//! The speed term is
//!
//! - straight (I1 = I2 = 0): `S = min(Vx, beta)` (speed rewarded up to beta),
//! - approach (I1 = 0, I2 = 1): `S = min(Vx, v_ramp) - max(0, Vx - v_ramp)` (slow down to
//!   line up for the curve: speed above the ramp costs as much as it would have earned),
//! - curve (I1 = I2 = 1): `S = alpha - |Vx - alpha|` (hold alpha),
//!
//! and `r = S cos(theta) - Vx |sin(theta)| - Vx |p| + C [fail]`.
//!
//! The paper's text as we have it lost the formulas themselves; this is the exact form dirl
//! implements, with every constant a field of [`RewardParams`].

use crate::error::{Result, SimError};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RewardKind {
    Eq6,
    Eq6Limit50,
    Eq7,
}

impl RewardKind {
    pub const NAMES: [&'static str; 3] = ["eq6", "eq6-limit50", "eq7"];

    pub fn from_name(name: &str) -> Result<Self> {
        match name {
            "eq6" => Ok(RewardKind::Eq6),
            "eq6-limit50" => Ok(RewardKind::Eq6Limit50),
            "eq7" => Ok(RewardKind::Eq7),
            other => Err(SimError::invalid(format!(
                "unknown reward {other:?}; expected one of {}",
                Self::NAMES.join(", ")
            ))),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            RewardKind::Eq6 => "eq6",
            RewardKind::Eq6Limit50 => "eq6-limit50",
            RewardKind::Eq7 => "eq7",
        }
    }
}

/// The constants of the rewards.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RewardParams {
    /// Target speed in curves (km/h).
    pub alpha: f64,
    /// Speed rewarded up to this on straights (km/h).
    pub beta: f64,
    /// d1 at or below which the car is in a curve (m).
    pub d_curve: f64,
    /// d1 at or below which a curve is near (m).
    pub d_approach: f64,
    /// Added on a crash or leaving the road.
    pub fail_penalty: f64,
    /// Speed limit of eq6-limit50 (km/h).
    pub limit: f64,
}

impl Default for RewardParams {
    fn default() -> Self {
        RewardParams { alpha: 50.0, beta: 200.0, d_curve: 10.0, d_approach: 50.0, fail_penalty: -200.0, limit: 50.0 }
    }
}

/// What a reward is computed from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RewardInput {
    /// speedX (km/h).
    pub vx: f64,
    /// angle (rad).
    pub angle: f64,
    /// trackPos.
    pub track_pos: f64,
    /// Distance to the next curve (m).
    pub d1: f64,
    /// The step ended the episode by a crash or by leaving the road.
    pub failed: bool,
}

/// The eq7 speed term `S` (see the module docs).
pub fn eq7_speed_term(p: &RewardParams, vx: f64, d1: f64) -> f64 {
    if d1 <= p.d_curve {
        p.alpha - (vx - p.alpha).abs()
    } else if d1 <= p.d_approach {
        let ramp = p.alpha + (p.beta - p.alpha) * (d1 - p.d_curve) / (p.d_approach - p.d_curve);
        vx.min(ramp) - (vx - ramp).max(0.0)
    } else {
        vx.min(p.beta)
    }
}

/// The reward of one step.
pub fn reward(kind: RewardKind, p: &RewardParams, x: &RewardInput) -> f64 {
    let lateral = x.vx * x.angle.sin().abs() + x.vx * x.track_pos.abs();
    let speed_term = match kind {
        RewardKind::Eq6 => x.vx,
        RewardKind::Eq6Limit50 => x.vx.min(p.limit),
        RewardKind::Eq7 => eq7_speed_term(p, x.vx, x.d1),
    };
    let fail = if x.failed { p.fail_penalty } else { 0.0 };
    speed_term * x.angle.cos() - lateral + fail
}

#[cfg(test)]
mod tests {
    use super::*;

    fn input(vx: f64, angle: f64, track_pos: f64, d1: f64) -> RewardInput {
        RewardInput { vx, angle, track_pos, d1, failed: false }
    }

    #[test]
    fn eq6_terms() {
        let p = RewardParams::default();
        // Progress only.
        assert_eq!(reward(RewardKind::Eq6, &p, &input(100.0, 0.0, 0.0, 200.0)), 100.0);
        // Heading error: cos and |sin| terms.
        let r = reward(RewardKind::Eq6, &p, &input(100.0, 0.3, 0.0, 200.0));
        assert!((r - (100.0 * 0.3f64.cos() - 100.0 * 0.3f64.sin())).abs() < 1e-9);
        // The sign of the heading error does not matter.
        assert_eq!(r, reward(RewardKind::Eq6, &p, &input(100.0, -0.3, 0.0, 200.0)));
        // Off-centre.
        assert!((reward(RewardKind::Eq6, &p, &input(100.0, 0.0, -0.5, 200.0)) - 50.0).abs() < 1e-9);
        // Crash penalty.
        let mut x = input(100.0, 0.0, 0.0, 200.0);
        x.failed = true;
        assert_eq!(reward(RewardKind::Eq6, &p, &x), -100.0);
    }

    #[test]
    fn eq6_limit50_limits_only_the_longitudinal_term() {
        let p = RewardParams::default();
        assert_eq!(reward(RewardKind::Eq6Limit50, &p, &input(120.0, 0.0, 0.0, 200.0)), 50.0);
        assert_eq!(reward(RewardKind::Eq6Limit50, &p, &input(30.0, 0.0, 0.0, 200.0)), 30.0);
        assert!((reward(RewardKind::Eq6Limit50, &p, &input(120.0, 0.0, 0.5, 200.0)) - (50.0 - 60.0)).abs() < 1e-9);
    }

    #[test]
    fn eq7_straight_rewards_speed_up_to_beta() {
        let p = RewardParams::default();
        assert_eq!(eq7_speed_term(&p, 150.0, 51.0), 150.0);
        assert_eq!(eq7_speed_term(&p, 250.0, 120.0), 200.0);
    }

    #[test]
    fn eq7_curve_holds_alpha() {
        let p = RewardParams::default();
        assert_eq!(eq7_speed_term(&p, 50.0, 0.0), 50.0);
        assert_eq!(eq7_speed_term(&p, 80.0, 5.0), 20.0);
        assert_eq!(eq7_speed_term(&p, 20.0, 10.0), 20.0);
    }

    #[test]
    fn eq7_approach_ramps_from_beta_to_alpha() {
        let p = RewardParams::default();
        // At d1 = 30 the ramp is halfway: 125 km/h.
        assert_eq!(eq7_speed_term(&p, 100.0, 30.0), 100.0);
        assert_eq!(eq7_speed_term(&p, 125.0, 30.0), 125.0);
        assert_eq!(eq7_speed_term(&p, 150.0, 30.0), 100.0);
        // Just inside d_approach the target is nearly beta.
        assert!((eq7_speed_term(&p, 199.0, 50.0) - 199.0).abs() < 1e-9);
    }

    #[test]
    fn eq7_keeps_the_lateral_terms_and_penalty() {
        let p = RewardParams::default();
        let r = reward(RewardKind::Eq7, &p, &input(50.0, 0.2, 0.4, 0.0));
        let want = 50.0 * 0.2f64.cos() - 50.0 * 0.2f64.sin() - 50.0 * 0.4;
        assert!((r - want).abs() < 1e-9);
        let mut x = input(50.0, 0.0, 0.0, 0.0);
        x.failed = true;
        assert_eq!(reward(RewardKind::Eq7, &p, &x), 50.0 - 200.0);
    }

    #[test]
    fn names_round_trip_and_unknown_names_are_errors() {
        for n in RewardKind::NAMES {
            assert_eq!(RewardKind::from_name(n).unwrap().name(), n);
        }
        let e = RewardKind::from_name("eq8").unwrap_err().to_string();
        assert!(e.contains("eq8") && e.contains("eq7"), "{e}");
    }
}
