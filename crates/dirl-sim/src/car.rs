//! The car: its figures and its drivetrain (engine torque curve, automatic gearbox, brakes,
//! aerodynamics). The figures are those of TORCS's car1-trb1, the car TORCS's SCR server races
//! by default, so speeds, lap times and sensors stay comparable with the DDPG-on-TORCS
//! literature; where a figure is an estimate of ours, its comment says so.

/// Air density (kg/m^3).
pub const AIR_DENSITY: f64 = 1.2;
/// Gravity (m/s^2).
pub const GRAVITY: f64 = 9.81;

/// A car's figures.
#[derive(Clone, Debug, PartialEq)]
pub struct CarSpec {
    /// Mass (kg).
    pub mass: f64,
    /// Body length, width, height (m).
    pub length: f64,
    pub width: f64,
    pub height: f64,
    /// Centre of gravity above the ground at rest (m; ours: TORCS gives 0.25 m above the
    /// car's reference plane).
    pub cog_height: f64,
    /// Share of the weight on the front axle.
    pub front_weight: f64,
    /// Wheelbase and track width (m; ours, typical of the body size).
    pub wheelbase: f64,
    pub track_width: f64,
    /// Wheel radius (m).
    pub wheel_radius: f64,
    /// Engine torque curve: (rpm, N.m), linear between points.
    pub torque_curve: Vec<(f64, f64)>,
    pub rev_limit_rpm: f64,
    pub idle_rpm: f64,
    /// Gear ratios: index 0 is reverse, 1..=6 the forward gears.
    pub gear_ratios: Vec<f64>,
    pub final_drive: f64,
    /// Drivetrain efficiency (ours).
    pub drivetrain_efficiency: f64,
    /// Time without drive torque while changing gear (s).
    pub shift_time: f64,
    /// Automatic gearbox: shift up at this rpm, down when the lower gear would turn below
    /// `downshift_rpm`.
    pub upshift_rpm: f64,
    pub downshift_rpm: f64,
    /// Tyre friction coefficient on the road, and the share of it left on grass.
    pub tyre_mu: f64,
    pub grass_grip: f64,
    /// Full steering lock (rad).
    pub steer_lock: f64,
    /// Total brake force at full pedal (N; ours: about 1.3 g) and the share on the front axle.
    pub max_brake_force: f64,
    pub brake_front_share: f64,
    /// Drag coefficient and frontal area (m^2).
    pub cx: f64,
    pub frontal_area: f64,
    /// Drag area of the wings (m^2): sum of area x sin(angle) of car1-trb1's front wing
    /// (0.25 m^2 at 6 deg) and rear wing (0.7 m^2 at 14 deg).
    pub wing_drag_area: f64,
    /// Downforce coefficient times area (m^2; ours, summing the body lift and wings of
    /// car1-trb1 into one figure).
    pub downforce_cla: f64,
    /// Rolling resistance coefficient (ours).
    pub rolling_resistance: f64,
    /// Suspension: rest length, travel (m), stiffness and damping per unit of chassis mass
    /// (rapier's ray-cast vehicle convention).
    pub suspension_rest: f64,
    pub suspension_travel: f64,
    pub suspension_stiffness: f64,
    pub suspension_compression: f64,
    pub suspension_relaxation: f64,
    /// Driver's eye relative to the centre of gravity: ahead and above (m).
    pub eye_ahead: f64,
    pub eye_height: f64,
}

impl Default for CarSpec {
    fn default() -> Self {
        CarSpec {
            mass: 1150.0,
            length: 4.52,
            width: 1.94,
            height: 1.2,
            cog_height: 0.40,
            front_weight: 0.52,
            wheelbase: 2.6,
            track_width: 1.6,
            wheel_radius: 0.33,
            torque_curve: vec![
                (0.0, 100.0),
                (1000.0, 160.0),
                (2000.0, 190.0),
                (3000.0, 280.0),
                (4000.0, 350.0),
                (5000.0, 405.0),
                (6000.0, 443.0),
                (7000.0, 465.0),
                (8000.0, 483.0),
                (9000.0, 415.0),
                (10000.0, 360.0),
            ],
            rev_limit_rpm: 9152.0,
            idle_rpm: 900.0,
            gear_ratios: vec![-4.0, 3.0, 1.9, 1.4, 1.1, 0.9, 0.77],
            final_drive: 4.5,
            drivetrain_efficiency: 0.9,
            shift_time: 0.15,
            upshift_rpm: 8600.0,
            downshift_rpm: 5500.0,
            tyre_mu: 1.6,
            grass_grip: 0.6,
            steer_lock: 0.366519,
            max_brake_force: 14_500.0,
            brake_front_share: 0.54,
            cx: 0.35,
            frontal_area: 1.92,
            wing_drag_area: 0.25 * 0.1045 + 0.7 * 0.2419,
            downforce_cla: 1.0,
            rolling_resistance: 0.015,
            suspension_rest: 0.30,
            suspension_travel: 0.15,
            suspension_stiffness: 50.0,
            suspension_compression: 3.5,
            suspension_relaxation: 5.0,
            eye_ahead: 0.75,
            eye_height: 0.95,
        }
    }
}

impl CarSpec {
    /// Engine torque at `rpm` (N.m), linear between the curve's points, 0 past the limiter.
    pub fn torque(&self, rpm: f64) -> f64 {
        if rpm >= self.rev_limit_rpm {
            return 0.0;
        }
        let c = &self.torque_curve;
        if rpm <= c[0].0 {
            return c[0].1;
        }
        for w in c.windows(2) {
            let ((r0, t0), (r1, t1)) = (w[0], w[1]);
            if rpm <= r1 {
                return t0 + (t1 - t0) * (rpm - r0) / (r1 - r0);
            }
        }
        c[c.len() - 1].1
    }

    /// Number of forward gears.
    pub fn forward_gears(&self) -> usize {
        self.gear_ratios.len() - 1
    }

    /// Engine speed (rpm) for a wheel speed (rad/s) in `gear` (no clutch slip).
    pub fn engine_rpm(&self, wheel_omega: f64, gear: i32) -> f64 {
        let ratio = self.ratio(gear);
        (wheel_omega * ratio * self.final_drive * 30.0 / std::f64::consts::PI).abs()
    }

    /// Ratio of `gear` (-1 reverse, 0 neutral, 1.. forward).
    pub fn ratio(&self, gear: i32) -> f64 {
        match gear {
            g if g < 0 => self.gear_ratios[0],
            0 => 0.0,
            g => self.gear_ratios[(g as usize).min(self.forward_gears())],
        }
    }
}

/// The drivetrain's state: gear, shifting, engine speed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Drivetrain {
    pub gear: i32,
    /// Time left in the current gear change (s).
    pub shift_left: f64,
    pub rpm: f64,
}

impl Default for Drivetrain {
    fn default() -> Self {
        Drivetrain { gear: 1, shift_left: 0.0, rpm: 900.0 }
    }
}

/// What the drivetrain asks of the wheels for one physics step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WheelDemand {
    /// Drive force at each rear wheel (N, positive forward).
    pub drive_force_per_rear_wheel: f64,
    /// Brake force at each front and each rear wheel (N).
    pub brake_force_front: f64,
    pub brake_force_rear: f64,
}

impl Drivetrain {
    /// Updates gear and rpm for the rear wheels' speed `wheel_omega` (rad/s) and returns what
    /// the wheels get for `throttle` and `brake` in [0, 1]. `manual_gear` overrides the
    /// automatic box (SCR clients choose their gear).
    pub fn update(&mut self, car: &CarSpec, wheel_omega: f64, throttle: f64, brake: f64, manual_gear: Option<i32>, dt: f64) -> WheelDemand {
        let max_gear = car.forward_gears() as i32;
        let target = match manual_gear {
            Some(g) => g.clamp(-1, max_gear),
            None => {
                let mut g = self.gear.max(1);
                let rpm = car.engine_rpm(wheel_omega, g);
                if rpm > car.upshift_rpm && g < max_gear {
                    g += 1;
                } else if g > 1 && car.engine_rpm(wheel_omega, g - 1) < car.downshift_rpm {
                    g -= 1;
                }
                g
            }
        };
        if target != self.gear {
            self.gear = target;
            self.shift_left = car.shift_time;
        }
        self.shift_left = (self.shift_left - dt).max(0.0);
        let wheel_rpm = car.engine_rpm(wheel_omega, self.gear);
        // Below idle the clutch slips: the engine holds at least idle speed and, pulling
        // away, a launch speed at which it makes useful torque.
        let floor = if throttle > 0.05 && self.gear != 0 { 3000.0 } else { car.idle_rpm };
        self.rpm = wheel_rpm.max(floor).min(car.rev_limit_rpm + 200.0);
        let mut drive = 0.0;
        // Throttle and brake act together (as in TORCS): a learned policy's brake output is
        // rarely exactly 0, and it must not cut the engine.
        if self.shift_left <= 0.0 && self.gear != 0 {
            let torque = throttle * car.torque(self.rpm);
            let ratio = car.ratio(self.gear);
            drive = torque * ratio * car.final_drive * car.drivetrain_efficiency / car.wheel_radius / 2.0;
        }
        let brake_total = brake * car.max_brake_force;
        WheelDemand {
            drive_force_per_rear_wheel: drive,
            brake_force_front: brake_total * car.brake_front_share / 2.0,
            brake_force_rear: brake_total * (1.0 - car.brake_front_share) / 2.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn torque_curve_interpolates_and_limits() {
        let c = CarSpec::default();
        assert_eq!(c.torque(8000.0), 483.0);
        assert!((c.torque(8500.0) - 449.0).abs() < 1e-9);
        assert_eq!(c.torque(9200.0), 0.0);
    }

    #[test]
    fn gearbox_shifts_up_and_down() {
        let c = CarSpec::default();
        let mut d = Drivetrain::default();
        // 30 m/s in first gear is far past the up-shift point.
        let omega = 30.0 / c.wheel_radius;
        d.update(&c, omega, 1.0, 0.0, None, 0.02);
        assert_eq!(d.gear, 2);
        assert!(d.shift_left > 0.0);
        let mut d = Drivetrain { gear: 5, shift_left: 0.0, rpm: 900.0 };
        d.update(&c, 10.0 / c.wheel_radius, 1.0, 0.0, None, 0.02);
        assert_eq!(d.gear, 4);
    }

    #[test]
    fn brake_and_throttle_act_together_and_brakes_split_front_rear() {
        let c = CarSpec::default();
        let mut d = Drivetrain::default();
        let w = d.update(&c, 20.0, 1.0, 1.0, None, 0.02);
        assert!(w.drive_force_per_rear_wheel > 0.0);
        assert!((2.0 * (w.brake_force_front + w.brake_force_rear) - c.max_brake_force).abs() < 1e-6);
        assert!(w.brake_force_front > w.brake_force_rear);
    }
}
