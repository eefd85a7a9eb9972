//! A quadrotor at a held altitude: translational dynamics with thrust and tilt limits, linear
//! drag on the airspeed, a cascaded position/attitude controller and Dryden wind.
//!
//! # Equations
//! State: position `p`, velocity `v` (horizontal, world axes) and the thrust axis' tilt `t`
//! ([`Tilt`]: `g t` is the horizontal thrust acceleration when the vertical thrust holds the
//! altitude, `T = m g √(1 + |t|²)`). With the set-point `(r, ṙ)`, the wind `w`, mass `m` and
//! drag `c` (N·s/m on the airspeed `v − w`):
//!
//! ```text
//! outer (position) loop   a* = k_p (r − p) + k_d (ṙ − v) + (c/m) v     (drag on ground speed compensated)
//! tilt command            t* = a*/g, scaled down to |t*| ≤ t_max = min(tan θ_max, √((T_max/(m g))² − 1))
//! inner (attitude) loop   ṫ = (t* − t)/τ                               (τ = 0: t = t*)
//! translation             ṗ = v,   v̇ = g t − (c/m)(v − w)
//! ```
//!
//! # What the gains predict
//! Without wind, limits or attitude lag (`τ = 0`) the error `e = r − p` of a held set-point obeys
//! `ë + k_d ė + k_p e = 0`: a second-order system with natural frequency `ω_n = √k_p` and damping
//! `ζ = k_d / (2 √k_p)`. A step set-point then overshoots by `exp(−ζπ/√(1 − ζ²))` at the peak
//! time `π / (ω_n √(1 − ζ²))` and stays within 2 % after at most `−ln(0.02 √(1 − ζ²)) / (ζ ω_n)`
//! (the envelope; `≈ 4/(ζ ω_n)`). The defaults `k_p = 4 s⁻²`, `k_d = 2.8 s⁻¹` give `ω_n = 2 rad/s`,
//! `ζ = 0.7`: 4.6 % overshoot at 2.20 s, settled within 2 % by 3.03 s. The attitude lag
//! (`τ = 0.05 s` by default) adds a pole at `−1/τ`, far from the outer loop's: the tests bound
//! what it changes. A mean wind `W` gives the steady offset `(c/m) W / k_p` downwind (no
//! integral action): every drone starts in that hover equilibrium, and as the mean is the same
//! for all, it moves no relative position; the gusts, which differ per drone, do.
//!
//! # Integration
//! Classical RK4 at the fixed step `h` ([`QuadrotorParams::step_s`], 5 ms by default), the
//! set-point and the wind held over the step. RK4's global error is `O(h⁴)` where the right-hand
//! side is smooth; at the instants the tilt limit starts or stops binding it is only Lipschitz and
//! the local error there is `O(h²)`. With the defaults (`h/τ = 0.1`, the stiffest pole `1/τ` well
//! inside RK4's stability region `|hλ| < 2.78`) the step-halving test measures the difference
//! between `h` and `h/2` on a 1 m step response below 1e-8 m (3.2e-9 m measured). With the
//! defaults the lag raises the overshoot from 4.60 % to 4.88 % and shortens the 2 % settling
//! from 2.99 s to 2.84 s (the tests bound both).

use super::dryden::{Dryden, WindParams};
use super::{SetPoint, Tilt, Vehicle, VehicleState};
use crate::motion::Vec2;
use serde::{Deserialize, Serialize};

/// Standard gravity, m/s².
pub const G: f64 = 9.806_65;

/// A quadrotor's parameters (the scenario's `[vehicle]` keys; [`QuadrotorParams::DEFAULT`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct QuadrotorParams {
    /// Mass, kg (> 0).
    pub mass_kg: f64,
    /// Linear drag on the airspeed, N·s/m (≥ 0).
    pub drag_ns_per_m: f64,
    /// Largest total thrust, N (> the weight `m g`; may be infinite).
    pub max_thrust_n: f64,
    /// Largest tilt of the thrust axis from vertical, degrees (in (0, 90]; 90 = none).
    pub max_tilt_deg: f64,
    /// The position loop's proportional gain `k_p`, 1/s² (> 0).
    pub position_gain: f64,
    /// The position loop's velocity gain `k_d`, 1/s (> 0).
    pub velocity_gain: f64,
    /// The attitude loop's time constant `τ`, seconds (≥ 0; 0 = the tilt follows at once).
    pub attitude_time_constant_s: f64,
    /// The integration step `h`, seconds (> 0).
    pub step_s: f64,
    /// The drones' altitude (the wind's altitude), metres.
    pub altitude_m: f64,
    /// The wind.
    pub wind: WindParams,
}

/// Why [`QuadrotorParams`] are unusable: the field, its value and what was expected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("`{field}` = {value}: expected {expected}")]
pub struct QuadrotorParamsError {
    /// The field (the scenario key without `vehicle.`).
    pub field: &'static str,
    /// The rejected value.
    pub value: f64,
    /// What was expected.
    pub expected: String,
}

impl QuadrotorParams {
    /// A 1.5 kg quadrotor, drag 0.3 N·s/m, thrust up to twice its weight, tilt up to 35°,
    /// `ω_n = 2 rad/s`, `ζ = 0.7`, `τ = 0.05 s`, 5 ms steps, at 10 m, no wind.
    pub const DEFAULT: QuadrotorParams = QuadrotorParams {
        mass_kg: 1.5,
        drag_ns_per_m: 0.3,
        max_thrust_n: 2.0 * 1.5 * G,
        max_tilt_deg: 35.0,
        position_gain: 4.0,
        velocity_gain: 2.8,
        attitude_time_constant_s: 0.05,
        step_s: 0.005,
        altitude_m: 10.0,
        wind: WindParams::CALM,
    };

    /// Checks every field (finite where it must be, in range).
    pub fn validate(&self) -> Result<(), QuadrotorParamsError> {
        let err = |field, value, expected: &str| {
            Err(QuadrotorParamsError {
                field,
                value,
                expected: expected.to_owned(),
            })
        };
        let pos = |v: f64| v.is_finite() && v > 0.0;
        if !pos(self.mass_kg) {
            return err("mass_kg", self.mass_kg, "a finite mass > 0 (kg)");
        }
        if !(self.drag_ns_per_m.is_finite() && self.drag_ns_per_m >= 0.0) {
            return err(
                "drag_ns_per_m",
                self.drag_ns_per_m,
                "a finite drag ≥ 0 (N·s/m)",
            );
        }
        let weight = self.mass_kg * G;
        if self.max_thrust_n.is_nan() || self.max_thrust_n <= weight {
            return err(
                "max_thrust_n",
                self.max_thrust_n,
                &format!("a thrust > the weight m·g = {weight:.3} N"),
            );
        }
        if !(self.max_tilt_deg > 0.0 && self.max_tilt_deg <= 90.0) {
            return err(
                "max_tilt_deg",
                self.max_tilt_deg,
                "an angle in (0, 90] (degrees)",
            );
        }
        if !pos(self.position_gain) {
            return err(
                "position_gain",
                self.position_gain,
                "a finite gain > 0 (1/s²)",
            );
        }
        if !pos(self.velocity_gain) {
            return err(
                "velocity_gain",
                self.velocity_gain,
                "a finite gain > 0 (1/s)",
            );
        }
        let tau = self.attitude_time_constant_s;
        if !(tau.is_finite() && (0.0..=10.0).contains(&tau)) {
            return err(
                "attitude_time_constant_s",
                tau,
                "a time in [0, 10] (seconds)",
            );
        }
        if !(pos(self.step_s) && self.step_s <= 0.1 && (tau == 0.0 || self.step_s <= tau)) {
            return err(
                "step_s",
                self.step_s,
                "a step in (0, 0.1] seconds and no longer than attitude_time_constant_s",
            );
        }
        if !(self.wind.speed_mps.is_finite() && (0.0..=60.0).contains(&self.wind.speed_mps)) {
            return err(
                "wind_mps",
                self.wind.speed_mps,
                "a wind speed in [0, 60] (m/s)",
            );
        }
        if !self.wind.direction_deg.is_finite() {
            return err(
                "wind_direction_deg",
                self.wind.direction_deg,
                "a finite angle (degrees)",
            );
        }
        Ok(())
    }

    /// The largest tilt tangent the controller commands: the tilt limit and the thrust limit.
    pub fn max_tilt_tangent(&self) -> f64 {
        let by_tilt = if self.max_tilt_deg >= 90.0 {
            f64::INFINITY
        } else {
            self.max_tilt_deg.to_radians().tan()
        };
        let ratio = self.max_thrust_n / (self.mass_kg * G);
        by_tilt.min((ratio * ratio - 1.0).max(0.0).sqrt())
    }

    /// `ω_n = √k_p`, rad/s.
    pub fn natural_frequency(&self) -> f64 {
        self.position_gain.sqrt()
    }

    /// `ζ = k_d / (2 √k_p)`.
    pub fn damping_ratio(&self) -> f64 {
        self.velocity_gain / (2.0 * self.position_gain.sqrt())
    }
}

/// One quadrotor ([module docs](self)).
#[derive(Debug, Clone)]
pub struct Quadrotor {
    params: QuadrotorParams,
    t_max: f64,
    set_point: SetPoint,
    p: Vec2,
    v: Vec2,
    tilt: Tilt,
    wind: Dryden,
}

/// `[p, v, t]` of the integrator.
#[derive(Debug, Clone, Copy)]
struct State {
    p: Vec2,
    v: Vec2,
    t: Tilt,
}

impl State {
    fn add(self, k: State, h: f64) -> State {
        State {
            p: self.p + k.p * h,
            v: self.v + k.v * h,
            t: self.t + k.t * h,
        }
    }
}

impl Quadrotor {
    /// A quadrotor holding `position`, in its hover equilibrium under the mean wind (at rest,
    /// tilted against the wind, pushed downwind by the steady offset), its gusts seeded `seed`.
    pub fn new(params: QuadrotorParams, position: Vec2, seed: u64) -> Self {
        let wind = Dryden::new(params.wind, params.altitude_m, params.step_s, seed);
        let mut q = Self {
            params,
            t_max: params.max_tilt_tangent(),
            set_point: SetPoint::hold(position),
            p: position,
            v: Vec2::zeros(),
            tilt: Tilt::zeros(),
            wind,
        };
        let dir = params.wind.direction_deg.to_radians();
        let mean = Vec2::new(dir.cos(), dir.sin()) * q.wind.axis().mean_mps;
        let k = params.drag_ns_per_m / params.mass_kg;
        // v = 0: g t = −k W and k_p e = g t, p = r − e.
        let tilt = -mean * (k / G);
        if tilt.norm() < q.t_max {
            q.tilt = tilt;
            q.p = position - tilt * (G / params.position_gain);
        }
        q
    }

    /// The parameters.
    pub fn params(&self) -> &QuadrotorParams {
        &self.params
    }

    /// The wind the drone feels now, m/s.
    pub fn wind(&self) -> Vec2 {
        self.wind.wind()
    }

    /// The set-point it tracks.
    pub fn set_point(&self) -> SetPoint {
        self.set_point
    }

    /// The tilt the controller commands in `s`.
    fn tilt_command(&self, s: &State) -> Tilt {
        let par = &self.params;
        let k = par.drag_ns_per_m / par.mass_kg;
        let a = (self.set_point.position - s.p) * par.position_gain
            + (self.set_point.velocity - s.v) * par.velocity_gain
            + s.v * k;
        let t = a / G;
        let n = t.norm();
        if n > self.t_max {
            t * (self.t_max / n)
        } else {
            t
        }
    }

    fn derivative(&self, s: &State, w: Vec2) -> State {
        let par = &self.params;
        let k = par.drag_ns_per_m / par.mass_kg;
        let cmd = self.tilt_command(s);
        let tau = par.attitude_time_constant_s;
        let (t, dt) = if tau == 0.0 {
            (cmd, Tilt::zeros())
        } else {
            (s.t, (cmd - s.t) / tau)
        };
        State {
            p: s.v,
            v: t * G - (s.v - w) * k,
            t: dt,
        }
    }

    /// One RK4 step of `h` seconds, the wind held, then the gusts advanced.
    fn rk4(&mut self, h: f64) {
        let w = self.wind.wind();
        let s = State {
            p: self.p,
            v: self.v,
            t: self.tilt,
        };
        let k1 = self.derivative(&s, w);
        let k2 = self.derivative(&s.add(k1, h / 2.0), w);
        let k3 = self.derivative(&s.add(k2, h / 2.0), w);
        let k4 = self.derivative(&s.add(k3, h), w);
        let sum = State {
            p: k1.p + (k2.p + k3.p) * 2.0 + k4.p,
            v: k1.v + (k2.v + k3.v) * 2.0 + k4.v,
            t: k1.t + (k2.t + k3.t) * 2.0 + k4.t,
        };
        let next = s.add(sum, h / 6.0);
        self.p = next.p;
        self.v = next.v;
        self.tilt = if self.params.attitude_time_constant_s == 0.0 {
            self.tilt_command(&next)
        } else {
            next.t
        };
        self.wind.advance();
    }
}

impl Vehicle for Quadrotor {
    fn command(&mut self, set_point: SetPoint) {
        self.set_point = set_point;
    }

    /// Advances by `dt` in `⌈dt / h⌉` equal RK4 steps of at most `h` (the world steps by `h`
    /// exactly, the step the gusts are discretized for).
    fn step(&mut self, dt: f64) {
        if dt <= 0.0 {
            return;
        }
        let h = self.params.step_s;
        let n = ((dt / h) - 1e-9).ceil().max(1.0) as u64;
        let sub = dt / n as f64;
        for _ in 0..n {
            self.rk4(sub);
        }
    }

    fn state(&self) -> VehicleState {
        VehicleState {
            position: self.p,
            velocity: self.v,
            tilt: self.tilt,
        }
    }
}
