//! # dirl-sim
//!
//! The pure-Rust core of dirl: many independent cars driving on TORCS tracks, stepped in
//! batches.
//!
//! - [`track`]: TORCS track files -> centre line, elevation, banking, sides, walls; queries
//!   (locate a point, distance to the next curve, range finders).
//! - [`car`]: the car's figures (TORCS car1-trb1) and its drivetrain (engine, gearbox, brakes).
//! - [`physics`]: one rapier world per car, with rapier's ray-cast vehicle controller.
//! - [`sensors`]: the SCR sensors, computed from the physics state and the track.
//! - [`reward`]: the DIRL paper's rewards (6) and (7).
//! - [`expert`]: a privileged driver that labels any state.
//! - [`env`] and [`vec_env`]: episodes, and a batch of them stepped in parallel.

pub mod car;
pub mod env;
pub mod error;
pub mod expert;
pub mod physics;
pub mod reward;
pub mod sensors;
pub mod track;
pub mod vec_env;

pub use error::{Result, SimError};
pub use track::Track;
