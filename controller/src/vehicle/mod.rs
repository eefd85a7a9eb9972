//! The vehicles that fly the formation: the seam between the world's truth and how a drone
//! moves when it is told to go somewhere.
//!
//! The world drives every drone through [`Vehicle`]: it commands a [`SetPoint`] (where the drone
//! should be now, and how fast that point moves), steps the vehicle by `dt`, and reads its
//! [`VehicleState`] (position, velocity, attitude). Two implementations:
//!
//! - [`Kinematic`]: the drone is at its set-point, always (perfect tracking, no inertia, no wind,
//!   level): the model of every launch before vehicles existed, and the default. A round flies
//!   with one command and one step, so its positions are bit for bit those of that model.
//! - [`Quadrotor`]: translational dynamics at a held altitude with thrust and tilt limits,
//!   linear drag on the airspeed, a cascaded position/attitude controller and a seeded Dryden
//!   wind ([`dryden`]), integrated by a fixed-step RK4 ([`quadrotor`] documents the equations, the
//!   gains' second-order prediction, the step and its error).
//!
//! Pure numerics: no clock (time is the `dt` handed in), randomness from the seed handed in.

pub mod dryden;
pub mod quadrotor;
#[cfg(test)]
mod tests;

pub use dryden::{Dryden, DrydenAxis, WindParams};
pub use quadrotor::{Quadrotor, QuadrotorParams, QuadrotorParamsError};

use crate::motion::Vec2;
use serde::{Deserialize, Serialize};

/// Where a drone should be: the position at this instant and the velocity of that point (the
/// feed-forward of a tracking controller; zero for a set-point held still).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SetPoint {
    /// Position, metres (world axes).
    pub position: Vec2,
    /// Velocity of the set-point, metres per second.
    pub velocity: Vec2,
}

impl SetPoint {
    /// A set-point held still at `position`.
    pub fn hold(position: Vec2) -> Self {
        Self {
            position,
            velocity: Vec2::zeros(),
        }
    }
}

/// The tilt of a drone in world axes: the tangent of the tilt of its thrust axis along world
/// `x` and `y` (`g · tilt` is the horizontal acceleration the thrust gives at a held
/// altitude). Level is zero; `|tilt| = tan(tilt angle)`.
pub type Tilt = Vec2;

/// What the world reads from a vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleState {
    /// Position, metres.
    pub position: Vec2,
    /// Velocity, metres per second.
    pub velocity: Vec2,
    /// Attitude as the thrust axis' tilt, [`Tilt`].
    pub tilt: Tilt,
}

impl VehicleState {
    /// The tilt angle from vertical, radians.
    pub fn tilt_angle(&self) -> f64 {
        self.tilt.norm().atan()
    }
}

/// One drone's motion model.
pub trait Vehicle {
    /// Commands the set-point the vehicle tracks from now on (until the next command).
    fn command(&mut self, set_point: SetPoint);
    /// Advances the vehicle by `dt` seconds (`dt >= 0`).
    fn step(&mut self, dt: f64);
    /// Its state now.
    fn state(&self) -> VehicleState;
}

/// Perfect tracking: the vehicle is at its set-point, at the set-point's velocity, level.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kinematic {
    set_point: SetPoint,
}

impl Kinematic {
    /// A kinematic vehicle at rest at `position`.
    pub fn new(position: Vec2) -> Self {
        Self {
            set_point: SetPoint::hold(position),
        }
    }
}

impl Vehicle for Kinematic {
    fn command(&mut self, set_point: SetPoint) {
        self.set_point = set_point;
    }
    fn step(&mut self, _dt: f64) {}
    fn state(&self) -> VehicleState {
        VehicleState {
            position: self.set_point.position,
            velocity: self.set_point.velocity,
            tilt: Tilt::zeros(),
        }
    }
}

/// Which motion model the drones of a run fly (the scenario's `[vehicle] model`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "kebab-case")]
pub enum VehicleModel {
    /// [`Kinematic`], the default.
    #[default]
    Kinematic,
    /// [`Quadrotor`] with these parameters.
    Quadrotor(QuadrotorParams),
}

impl VehicleModel {
    /// Whether the drones track their set-points exactly (the world then flies each round in one
    /// step and checks safety in closed form).
    pub fn is_kinematic(&self) -> bool {
        matches!(self, Self::Kinematic)
    }

    /// Drone `agent`'s vehicle at rest at `position`; `wind_seed` seeds its turbulence
    /// ([`wind_seed`] derives one per drone from a run's seed).
    pub fn build(&self, position: Vec2, wind_seed: u64) -> Airframe {
        match self {
            Self::Kinematic => Airframe::Kinematic(Kinematic::new(position)),
            Self::Quadrotor(p) => {
                Airframe::Quadrotor(Box::new(Quadrotor::new(*p, position, wind_seed)))
            }
        }
    }
}

/// The seed of drone `agent`'s turbulence in a run whose wind is seeded `seed` (SplitMix64 of
/// the two: every drone flies its own gusts).
pub fn wind_seed(seed: u64, agent: usize) -> u64 {
    let mut z = (seed ^ 0x57_1AD0_0000_0000)
        .wrapping_add((agent as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// One drone's vehicle, whichever model: what the world holds per drone.
#[derive(Debug, Clone)]
pub enum Airframe {
    /// [`Kinematic`].
    Kinematic(Kinematic),
    /// [`Quadrotor`].
    Quadrotor(Box<Quadrotor>),
}

impl Vehicle for Airframe {
    fn command(&mut self, set_point: SetPoint) {
        match self {
            Self::Kinematic(v) => v.command(set_point),
            Self::Quadrotor(v) => v.command(set_point),
        }
    }
    fn step(&mut self, dt: f64) {
        match self {
            Self::Kinematic(v) => v.step(dt),
            Self::Quadrotor(v) => v.step(dt),
        }
    }
    fn state(&self) -> VehicleState {
        match self {
            Self::Kinematic(v) => v.state(),
            Self::Quadrotor(v) => v.state(),
        }
    }
}
