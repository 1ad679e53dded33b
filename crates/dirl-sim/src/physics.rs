//! One rapier world per car: the road surface, the barriers of the track and the walls of its
//! `wall` borders as fixed triangle meshes (shared between all worlds: rapier's shapes are
//! reference-counted), and
//! the car as a chassis rigid body driven by rapier's `DynamicRayCastVehicleController`
//! (four ray-cast wheels with suspension and a friction-circle tyre limit).
//!
//! Frames: world x, y horizontal (as in TORCS), z up; the car's x forward, y left, z up.
//! Cars never interact, so each has its own world; that keeps every car's trajectory
//! independent of how many cars there are and of which thread steps it (see `vec_env`).

use glam::{Quat, Vec3};
use rapier3d::control::{DynamicRayCastVehicleController, WheelTuning};
use rapier3d::prelude::*;

use crate::car::{CarSpec, AIR_DENSITY, GRAVITY};
use crate::track::{CenterPose, Track};

const GROUP_CHASSIS: Group = Group::GROUP_1;
const GROUP_ROAD: Group = Group::GROUP_2;
const GROUP_WALL: Group = Group::GROUP_3;
const GROUP_WHEEL_RAY: Group = Group::GROUP_4;
/// Length of the barrier pieces (m): short pieces keep the broad phase from pairing the car
/// with barriers far away.
const WALL_PIECE_LENGTH: f64 = 20.0;
/// Ground extends this far beyond the barriers (m).
const GROUND_MARGIN: f64 = 3.0;
/// Barrier height above and depth below the road surface (m).
const WALL_TOP: f64 = 1.5;
const WALL_BOTTOM: f64 = -1.0;

/// How far above its suspension's top each wheel's ray starts (m), the rest length longer by
/// as much: rapier's ray-cast wheel measures the spring from where its ray starts, so the
/// spring, its travel and every force are those of `CarSpec`'s suspension, but a car that
/// lands hard enough to compress its springs past their travel (dirt-2's jumps) still finds
/// the road under its wheels. Rays from the top of the suspension itself start under the
/// road once the body sinks that far, miss it, and the car falls through the road.
const RAY_HEADROOM: f64 = 0.5;

/// Wheel order everywhere: front left, front right, rear left, rear right (as TORCS).
pub const WHEELS: usize = 4;

/// The track's collision shapes, built once and shared by every world.
#[derive(Clone)]
pub struct TrackShapes {
    road: SharedShape,
    walls: Vec<SharedShape>,
}

/// Lateral position of the barrier on each side (m from the centre line, left positive):
/// beyond the border and the side, where TORCS puts it (road edge + border width + side
/// width; at the road edge where both are 0). Every barrier stops cars, whatever its style.
pub fn barrier_offsets(track: &Track, p: &CenterPose) -> (f64, f64) {
    let half = track.width() / 2.0;
    (half + p.left_border + p.left_side, -(half + p.right_border + p.right_side))
}

/// The wall of a `wall` border, at one station.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BorderWall {
    /// Where it stands: the road edge (m from the centre line, left positive).
    pub lateral: f64,
    /// Its top above the road (m).
    pub height: f64,
}

/// The walls of `wall` borders on each side (left, right); `None` where the border is not a
/// wall. They stop cars at the road edge, in front of the side and the barrier.
pub fn border_walls(track: &Track, p: &CenterPose) -> (Option<BorderWall>, Option<BorderWall>) {
    let half = track.width() / 2.0;
    let wall = |lateral: f64| move |height: f64| BorderWall { lateral, height };
    (p.left_border_wall.map(wall(half)), p.right_border_wall.map(wall(-half)))
}

/// Vertical strips along the stations where `wall` gives a (lateral, top) position, from
/// [`WALL_BOTTOM`] to that top, in pieces of `per_piece` stations; a strip ends where `wall`
/// gives `None`.
fn wall_strips(track: &Track, per_piece: usize, wall: impl Fn(&CenterPose) -> Option<(f64, f64)>) -> Vec<SharedShape> {
    let st = track.stations();
    let n = st.len();
    let mut out = Vec::new();
    let mut verts: Vec<Vector> = Vec::new();
    let flush = |verts: &mut Vec<Vector>, out: &mut Vec<SharedShape>| {
        let m = verts.len() / 2;
        if m >= 2 {
            let tris: Vec<[u32; 3]> = (0..m as u32 - 1)
                .flat_map(|j| {
                    let (a, b) = (2 * j, 2 * (j + 1));
                    [[a, b, b + 1], [a, b + 1, a + 1]]
                })
                .collect();
            out.push(SharedShape::trimesh(std::mem::take(verts), tris).expect("wall mesh"));
        }
        verts.clear();
    };
    for k in 0..=n {
        let p = &st[k % n];
        match wall(p) {
            Some((lat, top)) => {
                verts.push(surface_point(p, lat, WALL_BOTTOM));
                verts.push(surface_point(p, lat, top));
                if verts.len() / 2 > per_piece {
                    let last = [verts[verts.len() - 2], verts[verts.len() - 1]];
                    flush(&mut verts, &mut out);
                    verts.extend(last);
                }
            }
            None => flush(&mut verts, &mut out),
        }
    }
    flush(&mut verts, &mut out);
    out
}

fn surface_point(p: &CenterPose, lateral: f64, dz: f64) -> Vector {
    let (nx, ny) = (-p.heading.sin(), p.heading.cos());
    Vector::new(
        (p.x + nx * lateral) as f32,
        (p.y + ny * lateral) as f32,
        (p.z + lateral * p.bank.tan() + dz) as f32,
    )
}

impl TrackShapes {
    pub fn build(track: &Track) -> Self {
        let st = track.stations();
        let n = st.len();
        // Road and run-off: four vertices a station (right outer, right edge, left edge,
        // left outer), three quads between stations.
        let half = track.width() / 2.0;
        let mut verts = Vec::with_capacity(4 * n);
        for p in st {
            let (left, right) = barrier_offsets(track, p);
            for lat in [right - GROUND_MARGIN, -half, half, left + GROUND_MARGIN] {
                verts.push(surface_point(p, lat, 0.0));
            }
        }
        let mut tris = Vec::with_capacity(6 * n);
        for i in 0..n {
            let (a, b) = (4 * i as u32, 4 * ((i + 1) % n) as u32);
            for k in 0..3 {
                tris.push([a + k, b + k, b + k + 1]);
                tris.push([a + k, b + k + 1, a + k + 1]);
            }
        }
        let road = SharedShape::trimesh(verts, tris).expect("the road mesh is built from a valid station table");

        // Barriers: vertical strips, in pieces of about WALL_PIECE_LENGTH.
        let per_piece = ((WALL_PIECE_LENGTH / track.station_spacing()).round() as usize).max(1);
        let mut walls = Vec::new();
        let mut i = 0;
        while i < n {
            let end = (i + per_piece).min(n);
            let mut verts = Vec::new();
            let mut tris = Vec::new();
            for k in i..=end {
                let p = &st[k % n];
                let (left, right) = barrier_offsets(track, p);
                for lat in [left, right] {
                    verts.push(surface_point(p, lat, WALL_BOTTOM));
                    verts.push(surface_point(p, lat, WALL_TOP));
                }
            }
            for j in 0..(end - i) as u32 {
                let (a, b) = (4 * j, 4 * (j + 1));
                for side in [0, 2] {
                    tris.push([a + side, b + side, b + side + 1]);
                    tris.push([a + side, b + side + 1, a + side + 1]);
                }
            }
            walls.push(SharedShape::trimesh(verts, tris).expect("barrier mesh"));
            i = end;
        }
        // The walls of `wall` borders, at the road edges.
        let at = |w: Option<BorderWall>| w.map(|w| (w.lateral, w.height));
        walls.extend(wall_strips(track, per_piece, |p| at(border_walls(track, p).0)));
        walls.extend(wall_strips(track, per_piece, |p| at(border_walls(track, p).1)));
        TrackShapes { road, walls }
    }
}

/// Where to put the car: position of the centre of gravity, heading, roll and pitch (rad),
/// and forward speed (m/s).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Placement {
    pub position: [f64; 3],
    pub yaw: f64,
    pub roll: f64,
    pub pitch: f64,
    pub speed: f64,
}

/// The chassis state, in world coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChassisState {
    pub position: Vec3,
    pub rotation: Quat,
    pub linvel: Vec3,
    pub angvel: Vec3,
}

impl ChassisState {
    /// Velocity in the car's frame (x forward, y left, z up), m/s.
    pub fn local_velocity(&self) -> Vec3 {
        self.rotation.inverse() * self.linvel
    }
    /// Heading: the direction of the car's x axis in the ground plane (rad).
    pub fn yaw(&self) -> f64 {
        let f = self.rotation * Vec3::X;
        (f.y as f64).atan2(f.x as f64)
    }
}

/// Controls for one physics step, after the drivetrain.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct WheelControls {
    /// Steering angle of the front wheels (rad, positive left).
    pub steer_angle: f64,
    pub drive_force_per_rear_wheel: f64,
    pub brake_force_front: f64,
    pub brake_force_rear: f64,
    /// Friction coefficient under each wheel.
    pub grip: [f64; WHEELS],
}

/// A car in its own world.
pub struct CarWorld {
    world: PhysicsWorld,
    chassis: RigidBodyHandle,
    chassis_collider: ColliderHandle,
    vehicle: DynamicRayCastVehicleController,
    dt: f32,
}

impl CarWorld {
    /// A world with the track and a car at `placement`. `dt` is the physics step (s).
    pub fn new(shapes: &TrackShapes, car: &CarSpec, placement: &Placement, dt: f64) -> Self {
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::new(0.0, 0.0, -GRAVITY as f32);
        world.integration_parameters.dt = dt as f32;
        world.colliders.insert(
            ColliderBuilder::new(shapes.road.clone())
                .collision_groups(InteractionGroups::new(GROUP_ROAD, GROUP_WHEEL_RAY, InteractionTestMode::And)),
        );
        for w in &shapes.walls {
            world.colliders.insert(
                ColliderBuilder::new(w.clone())
                    .collision_groups(InteractionGroups::new(GROUP_WALL, GROUP_CHASSIS, InteractionTestMode::And))
                    .friction(0.3),
            );
        }
        let [x, y, z] = placement.position;
        let rotation = Quat::from_rotation_z(placement.yaw as f32)
            * Quat::from_rotation_y(placement.pitch as f32)
            * Quat::from_rotation_x(placement.roll as f32);
        let velocity = rotation * Vec3::new(placement.speed as f32, 0.0, 0.0);
        let (l, w, h) = (car.length as f32, car.width as f32, car.height as f32);
        let m = car.mass as f32;
        let inertia = Vec3::new(m / 12.0 * (w * w + h * h), m / 12.0 * (l * l + h * h), m / 12.0 * (l * l + w * w));
        let body = RigidBodyBuilder::dynamic()
            .pose(Pose::from_parts(Vec3::new(x as f32, y as f32, z as f32), rotation))
            .linvel(velocity)
            .can_sleep(false)
            .additional_mass_properties(MassProperties::new(Vec3::ZERO, m, inertia));
        let chassis = world.bodies.insert(body);
        // The body box sits from 0.15 m above the ground up; density 0: mass is set above.
        let box_bottom = 0.15 - car.cog_height as f32;
        let collider = ColliderBuilder::cuboid(l / 2.0, w / 2.0, (h - 0.15) / 2.0)
            .translation(Vec3::new(0.0, 0.0, box_bottom + (h - 0.15) / 2.0))
            .density(0.0)
            .friction(0.3)
            .collision_groups(InteractionGroups::new(GROUP_CHASSIS, GROUP_WALL, InteractionTestMode::And));
        let chassis_collider = world.colliders.insert_with_parent(collider, chassis, &mut world.bodies);

        let mut vehicle = DynamicRayCastVehicleController::new(chassis);
        vehicle.index_up_axis = 2;
        vehicle.index_forward_axis = 0;
        let tuning = WheelTuning {
            suspension_stiffness: car.suspension_stiffness as f32,
            suspension_compression: car.suspension_compression as f32,
            suspension_damping: car.suspension_relaxation as f32,
            max_suspension_travel: car.suspension_travel as f32,
            side_friction_stiffness: 1.0,
            friction_slip: car.tyre_mu as f32,
            max_suspension_force: 60_000.0,
        };
        // Hard points: at rest the springs are compressed by g / (4 * stiffness).
        let static_compression = (GRAVITY / 4.0 / car.suspension_stiffness) as f32;
        let hard_z = (car.suspension_rest + RAY_HEADROOM) as f32 + car.wheel_radius as f32 - static_compression - car.cog_height as f32;
        let front = ((1.0 - car.front_weight) * car.wheelbase) as f32;
        let rear = -(car.front_weight * car.wheelbase) as f32;
        let half_track = (car.track_width / 2.0) as f32;
        for (wx, wy) in [(front, half_track), (front, -half_track), (rear, half_track), (rear, -half_track)] {
            vehicle.add_wheel(
                Vec3::new(wx, wy, hard_z),
                -Vec3::Z,
                -Vec3::Y,
                (car.suspension_rest + RAY_HEADROOM) as f32,
                car.wheel_radius as f32,
                &tuning,
            );
        }
        CarWorld { world, chassis, chassis_collider, vehicle, dt: dt as f32 }
    }

    /// Advances the world by one physics step; returns whether the chassis touches a barrier.
    pub fn step(&mut self, car: &CarSpec, c: &WheelControls) -> bool {
        let dt = self.dt;
        for (i, wheel) in self.vehicle.wheels_mut().iter_mut().enumerate() {
            let front = i < 2;
            wheel.steering = if front { c.steer_angle as f32 } else { 0.0 };
            let mut brake = if front { c.brake_force_front } else { c.brake_force_rear };
            // rapier's controller ignores a wheel's brake while it has an engine force, so a
            // driven wheel gets the difference: drive minus brake, or the brake's excess.
            let mut drive = if front { 0.0 } else { c.drive_force_per_rear_wheel };
            let net = drive - brake;
            (drive, brake) = if net > 0.0 { (net, 0.0) } else { (0.0, -net) };
            wheel.engine_force = drive as f32;
            // Anti-lock: no wheel brakes harder than its grip (friction coefficient times its
            // load), so a braking wheel keeps most of its side grip and the car stays stable.
            brake = brake.min(c.grip[i] * wheel.wheel_suspension_force as f64);
            // rapier's `brake` is the largest impulse the brake may apply in a step.
            wheel.brake = (brake * dt as f64) as f32;
            wheel.friction_slip = c.grip[i] as f32;
        }
        let filter = QueryFilter::default()
            .groups(InteractionGroups::new(GROUP_WHEEL_RAY, GROUP_ROAD, InteractionTestMode::And))
            .exclude_rigid_body(self.chassis);
        let w = &mut self.world;
        let queries = w.broad_phase.as_query_pipeline_mut(w.narrow_phase.query_dispatcher(), &mut w.bodies, &mut w.colliders, filter);
        self.vehicle.update_vehicle(dt, queries);

        // Aerodynamic drag (body and wings) and downforce, and rolling resistance, as impulses at the centre of
        // gravity.
        let body = &mut w.bodies[self.chassis];
        let v = body.linvel();
        let speed = v.length();
        let up = *body.rotation() * Vec3::Z;
        let q = 0.5 * AIR_DENSITY as f32 * speed * speed;
        let mut force = -v.normalize_or_zero() * (q * (car.cx * car.frontal_area + car.wing_drag_area) as f32);
        force -= up * (q * car.downforce_cla as f32);
        let rolling = (car.rolling_resistance * car.mass * GRAVITY) as f32 * (speed / 0.5).tanh();
        force -= v.normalize_or_zero() * rolling;
        body.apply_impulse(force * dt, true);

        w.step();
        w.narrow_phase
            .contact_pairs_with(self.chassis_collider)
            .any(|pair| pair.has_any_active_contact())
    }

    pub fn chassis(&self) -> ChassisState {
        let b = &self.world.bodies[self.chassis];
        ChassisState { position: b.translation(), rotation: *b.rotation(), linvel: b.linvel(), angvel: b.angvel() }
    }

    /// Accumulated rotation angle of each wheel (rad); its rate is the wheel spin velocity.
    pub fn wheel_rotations(&self) -> [f64; WHEELS] {
        let mut out = [0.0; WHEELS];
        for (o, w) in out.iter_mut().zip(self.vehicle.wheels()) {
            *o = w.rotation as f64;
        }
        out
    }

    /// Whether each wheel touches the ground.
    pub fn wheels_in_contact(&self) -> [bool; WHEELS] {
        let mut out = [false; WHEELS];
        for (o, w) in out.iter_mut().zip(self.vehicle.wheels()) {
            *o = w.raycast_info().is_in_contact;
        }
        out
    }

    /// World positions of the wheels' contact points (or where they would touch).
    pub fn wheel_contact_points(&self) -> [Vec3; WHEELS] {
        let mut out = [Vec3::ZERO; WHEELS];
        for (o, w) in out.iter_mut().zip(self.vehicle.wheels()) {
            *o = w.raycast_info().contact_point_ws;
        }
        out
    }
}
