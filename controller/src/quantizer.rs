//! The log-polar quantizer of the paper (eqs. 2-3), rounding, and the weight `ω`.
//!
//! A relative position is a polar value `(r, θ)`; its cell is `(k, s)` with
//! `k = I(r) = round(log_a r)` and `s = I(θ) = round(θ / θ_b) mod M`, `θ_b = 2π / M`.

use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;
use std::fmt;

/// Rounds to the nearest integer, halves away from zero, so that `round(-x) = -round(x)`.
///
/// This is the rounding of the z-system (eq. 5): with it every gossip step keeps `Σ z`.
/// Returns the rounded value as `f64` (it may exceed the range of the integer types).
///
/// ```
/// use controller::round_half_away;
/// assert_eq!(round_half_away(2.5), 3.0);
/// assert_eq!(round_half_away(-2.5), -3.0);
/// assert_eq!(round_half_away(-0.4), 0.0);
/// ```
#[inline]
pub fn round_half_away(x: f64) -> f64 {
    // `f64::round` rounds half-way cases away from zero.
    x.round()
}

/// The weight `ω` of the gossip law, validated in the open interval `(1/2, 3/4)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(transparent)]
pub struct Omega(f64);

/// `ω` outside the open interval `(1/2, 3/4)`, or not a number.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("omega = {value}: expected a number in the open interval (0.5, 0.75)")]
pub struct OmegaError {
    /// `ω` as given, so the message can quote it.
    pub value: f64,
}

impl Omega {
    /// Validates `ω ∈ (1/2, 3/4)`.
    pub fn new(value: f64) -> Result<Self, OmegaError> {
        if value.is_finite() && value > 0.5 && value < 0.75 {
            Ok(Self(value))
        } else {
            Err(OmegaError { value })
        }
    }

    /// The value of `ω`.
    pub fn get(self) -> f64 {
        self.0
    }

    /// `round(ω · d)`, rounding halves away from zero: the integer step of eq. 5.
    #[inline]
    pub fn round_times(self, d: i64) -> i64 {
        // |ω·d| < |d|, so the result fits in i64.
        round_half_away(self.0 * d as f64) as i64
    }

    /// Whether `ω · d`, computed as [`Omega::round_times`] computes it (one `f64` product),
    /// is exactly a half-integer: a tie, which [`round_half_away`] sends away from zero.
    ///
    /// ```
    /// use controller::Omega;
    /// assert!(Omega::new(0.625)?.is_tie(4)); // 2.5
    /// assert!(!Omega::new(0.6)?.is_tie(5)); // 3.0
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    #[inline]
    pub fn is_tie(self, d: i64) -> bool {
        let x = self.0 * d as f64;
        (x - x.trunc()).abs() == 0.5
    }

    /// The smallest difference `d` in `1..=max_d` whose step `ω · d` is a tie
    /// ([`Omega::is_tie`]), `None` if there is none. `ω = 0.625` has ties at `d = 4, 12, …`;
    /// `ω = 0.6` has none at any `d`.
    pub fn first_tie(self, max_d: i64) -> Option<i64> {
        (1..=max_d).find(|&d| self.is_tie(d))
    }
}

impl fmt::Display for Omega {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

/// How the angular `mean_ω` normalises the difference `θ_j ⊕ -θ_i` before scaling by `ω`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AngleUpdate {
    /// Exactly as the paper writes it: the difference is normalised to `[0, 2π)`.
    /// It does not keep `Σ z_θ (mod M)`; see docs/model.md §2.
    Paper,
    /// The signed, shortest-arc difference in `[-π, π)` (the default).
    #[default]
    ShortestArc,
}

impl AngleUpdate {
    /// The name used in scenario files and reports (`paper`, `shortest-arc`).
    pub fn name(self) -> &'static str {
        match self {
            AngleUpdate::Paper => "paper",
            AngleUpdate::ShortestArc => "shortest-arc",
        }
    }

    /// Normalises an angular index difference `d` (in units of `θ_b`) for this update:
    /// `paper` into `0..m`, `shortest-arc` into the integers of `[-m/2, m/2)`.
    #[inline]
    pub fn normalize(self, d: i64, m: u32) -> i64 {
        let m = i64::from(m);
        let r = d.rem_euclid(m);
        match self {
            AngleUpdate::Paper => r,
            AngleUpdate::ShortestArc => {
                if 2 * r >= m {
                    r - m
                } else {
                    r
                }
            }
        }
    }

    /// Normalises an angle difference in radians: `paper` into `[0, 2π)`,
    /// `shortest-arc` into `[-π, π)`. A difference within `1e-9` rad below the upper end
    /// is taken as the lower end, so that rounding noise on lattice angles (which are exact
    /// multiples of `θ_b`) cannot flip a difference across the cut.
    pub fn normalize_radians(self, d: f64) -> f64 {
        const EPS: f64 = 1e-9;
        let w = wrap_0_2pi(d);
        let w = if w > TAU - EPS { 0.0 } else { w };
        match self {
            AngleUpdate::Paper => w,
            AngleUpdate::ShortestArc => {
                if w >= std::f64::consts::PI - EPS {
                    w - TAU
                } else {
                    w
                }
            }
        }
    }
}

impl fmt::Display for AngleUpdate {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Wraps an angle into `[0, 2π)`.
pub fn wrap_0_2pi(theta: f64) -> f64 {
    let w = theta.rem_euclid(TAU);
    // rem_euclid can return TAU itself for tiny negative inputs.
    if w >= TAU { 0.0 } else { w }
}

/// Wraps an angle into `[-π, π)`.
pub fn wrap_pm_pi(theta: f64) -> f64 {
    let w = wrap_0_2pi(theta);
    if w >= std::f64::consts::PI {
        w - TAU
    } else {
        w
    }
}

/// A cell of the lattice `W`: radius `a^k`, angle `s · θ_b`, `s in 0..M`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Cell {
    /// Radial index `k = I(r)`.
    pub k: i32,
    /// Angular index `s = I(θ)`, in `0..M`.
    pub s: u32,
}

impl Cell {
    /// A cell from its two indices (no range check on `s`; see [`LogPolarQuantizer::check_cell`]).
    pub const fn new(k: i32, s: u32) -> Self {
        Self { k, s }
    }
}

impl fmt::Display for Cell {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "(k={}, s={})", self.k, self.s)
    }
}

/// A relative position in polar coordinates: `r` in metres, `theta` in radians.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Polar {
    /// Distance, metres (`> 0` to be quantizable).
    pub r: f64,
    /// Bearing, radians, world frame (any value; normalised where needed).
    pub theta: f64,
}

impl Polar {
    /// A polar value.
    pub const fn new(r: f64, theta: f64) -> Self {
        Self { r, theta }
    }

    /// From cartesian `(x, y)` metres.
    pub fn from_cartesian(x: f64, y: f64) -> Self {
        Self {
            r: x.hypot(y),
            theta: wrap_0_2pi(y.atan2(x)),
        }
    }

    /// To cartesian `(x, y)` metres.
    pub fn to_cartesian(self) -> (f64, f64) {
        (self.r * self.theta.cos(), self.r * self.theta.sin())
    }
}

/// Invalid quantizer parameters.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum QuantizerError {
    /// The step radius is not a finite number `> 1`.
    #[error("step radius a = {a}: expected a finite number > 1")]
    StepRadius {
        /// The step radius `a` as given, so the message can quote it.
        a: f64,
    },
    /// Fewer than two sectors, or too many.
    #[error("sectors M = {m}: expected an integer in 2..={max}", max = LogPolarQuantizer::MAX_SECTORS)]
    Sectors {
        /// The number of sectors `M` as given, so the message can quote it.
        m: u32,
    },
}

/// A value that cannot be quantized.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum QuantizeError {
    /// `r` is not finite or not `> 0`.
    #[error("radius r = {r}: expected a finite number > 0")]
    Radius {
        /// The radius as given (for a cartesian value, its `hypot`), metres.
        r: f64,
    },
    /// `θ` is not finite.
    #[error("angle theta = {theta}: expected a finite number")]
    Angle {
        /// The angle as given, radians.
        theta: f64,
    },
    /// The radial index does not fit in `i32`.
    #[error("radius r = {r}: its index log_a r = {index} is out of range")]
    IndexRange {
        /// The radius as given, metres.
        r: f64,
        /// `log_a r`.
        index: f64,
    },
    /// An angular index outside `0..M`.
    #[error("cell {cell}: angular index must be in 0..{m}")]
    Sector {
        /// The cell as given, with its out-of-range angular index `s`.
        cell: Cell,
        /// This quantizer's number of sectors `M`.
        m: u32,
    },
}

/// The log-polar quantizer: step radius `a > 1`, `M >= 2` sectors.
///
/// ```
/// use controller::{LogPolarQuantizer, Polar, Cell};
/// let q = LogPolarQuantizer::new(1.25, 16)?;
/// let cell = q.cell(Polar::new(5.0, 0.0))?;
/// assert_eq!(cell, Cell { k: 7, s: 0 });
/// assert!((q.value(cell).r - 1.25f64.powi(7)).abs() < 1e-12);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LogPolarQuantizer {
    a: f64,
    m: u32,
    #[serde(skip)]
    ln_a: f64,
}

impl LogPolarQuantizer {
    /// The largest number of sectors `M` that [`LogPolarQuantizer::new`] accepts (2^16).
    pub const MAX_SECTORS: u32 = 1 << 16;

    /// Validates `a > 1` (finite) and `2 <= m <= MAX_SECTORS`.
    pub fn new(a: f64, m: u32) -> Result<Self, QuantizerError> {
        if !(a.is_finite() && a > 1.0) {
            return Err(QuantizerError::StepRadius { a });
        }
        if !(2..=Self::MAX_SECTORS).contains(&m) {
            return Err(QuantizerError::Sectors { m });
        }
        Ok(Self { a, m, ln_a: a.ln() })
    }

    /// The step radius `a`.
    pub fn step_radius(&self) -> f64 {
        self.a
    }

    /// The number of sectors `M`.
    pub fn sectors(&self) -> u32 {
        self.m
    }

    /// The step angle `θ_b = 2π / M`, radians.
    pub fn step_angle(&self) -> f64 {
        TAU / f64::from(self.m)
    }

    /// `log_a r` (no rounding), for finite `r > 0`.
    pub fn log_a(&self, r: f64) -> Result<f64, QuantizeError> {
        if !(r.is_finite() && r > 0.0) {
            return Err(QuantizeError::Radius { r });
        }
        Ok(r.ln() / self.ln_a)
    }

    /// Radial index `I(r) = round(log_a r)`.
    pub fn radial_index(&self, r: f64) -> Result<i32, QuantizeError> {
        let index = self.log_a(r)?;
        let k = round_half_away(index);
        if k < f64::from(i32::MIN) || k > f64::from(i32::MAX) {
            return Err(QuantizeError::IndexRange { r, index });
        }
        Ok(k as i32)
    }

    /// Radial value of an index: `a^k`.
    pub fn radial_value(&self, k: i32) -> f64 {
        self.a.powi(k)
    }

    /// `Q(r) = a^I(r)`.
    pub fn radial_q(&self, r: f64) -> Result<f64, QuantizeError> {
        Ok(self.radial_value(self.radial_index(r)?))
    }

    /// Radial `diff(r_i, r_j) = r_i / r_j`.
    pub fn radial_diff(r_i: f64, r_j: f64) -> f64 {
        r_i / r_j
    }

    /// Radial `mean_ω(r_i, r_j) = r_i^(1-ω) · r_j^ω`.
    pub fn radial_mean(omega: Omega, r_i: f64, r_j: f64) -> f64 {
        r_i.powf(1.0 - omega.get()) * r_j.powf(omega.get())
    }

    /// The closed range `[a^(k-1/2), a^(k+1/2)]` of radii whose index is `k` (up to its ends).
    pub fn radial_region(&self, k: i32) -> (f64, f64) {
        let k = f64::from(k);
        (self.a.powf(k - 0.5), self.a.powf(k + 0.5))
    }

    /// Angular index `I(θ) = round(θ / θ_b) mod M`.
    pub fn angular_index(&self, theta: f64) -> Result<u32, QuantizeError> {
        if !theta.is_finite() {
            return Err(QuantizeError::Angle { theta });
        }
        let t = wrap_0_2pi(theta) / self.step_angle();
        let s = round_half_away(t) as i64;
        Ok(s.rem_euclid(i64::from(self.m)) as u32)
    }

    /// Angular value of an index: `s · θ_b`, radians in `[0, 2π)`.
    pub fn angular_value(&self, s: u32) -> f64 {
        f64::from(s % self.m) * self.step_angle()
    }

    /// `Q(θ) = I(θ) · θ_b`.
    pub fn angular_q(&self, theta: f64) -> Result<f64, QuantizeError> {
        Ok(self.angular_value(self.angular_index(theta)?))
    }

    /// Angular `diff(θ_i, θ_j) = θ_i ⊕ -θ_j`, in `[0, 2π)`.
    pub fn angular_diff(theta_i: f64, theta_j: f64) -> f64 {
        wrap_0_2pi(theta_i - theta_j)
    }

    /// Angular `mean_ω(θ_i, θ_j) = θ_i ⊕ ω·(θ_j ⊕ -θ_i)`, the difference normalised as
    /// `update` says; result in `[0, 2π)`.
    pub fn angular_mean(omega: Omega, update: AngleUpdate, theta_i: f64, theta_j: f64) -> f64 {
        let d = update.normalize_radians(theta_j - theta_i);
        wrap_0_2pi(theta_i + omega.get() * d)
    }

    /// The cell `Q(y)` of a polar value: `k = round(log_a r)`, `s = round(θ / θ_b) mod M`
    /// (halves away from zero).
    pub fn cell(&self, y: Polar) -> Result<Cell, QuantizeError> {
        Ok(Cell {
            k: self.radial_index(y.r)?,
            s: self.angular_index(y.theta)?,
        })
    }

    /// The cell of a cartesian value `(x, y)` metres.
    pub fn cell_of_cartesian(&self, x: f64, y: f64) -> Result<Cell, QuantizeError> {
        if !(x.is_finite() && y.is_finite()) {
            return Err(QuantizeError::Radius { r: x.hypot(y) });
        }
        self.cell(Polar::from_cartesian(x, y))
    }

    /// `Q(y)` as a polar value.
    pub fn quantize(&self, y: Polar) -> Result<Polar, QuantizeError> {
        Ok(self.value(self.cell(y)?))
    }

    /// The polar value of a cell: `(a^k, s · θ_b)`.
    pub fn value(&self, cell: Cell) -> Polar {
        Polar {
            r: self.radial_value(cell.k),
            theta: self.angular_value(cell.s),
        }
    }

    /// The cartesian value `(x, y)` metres of a cell.
    pub fn cartesian(&self, cell: Cell) -> (f64, f64) {
        self.value(cell).to_cartesian()
    }

    /// Checks that the angular index of a cell is in `0..M`.
    pub fn check_cell(&self, cell: Cell) -> Result<Cell, QuantizeError> {
        if cell.s < self.m {
            Ok(cell)
        } else {
            Err(QuantizeError::Sector { cell, m: self.m })
        }
    }

    /// The angular index difference `s_i - s_j` reduced into `0..M`.
    pub fn sector_sub(&self, s_i: u32, s_j: u32) -> u32 {
        (i64::from(s_i) - i64::from(s_j)).rem_euclid(i64::from(self.m)) as u32
    }

    /// The angular index sum `s_i + s_j` reduced into `0..M`.
    pub fn sector_add(&self, s_i: u32, d: i64) -> u32 {
        (i64::from(s_i) + d).rem_euclid(i64::from(self.m)) as u32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn construction_rejects_bad_parameters() {
        for a in [1.0, f64::NAN, f64::INFINITY] {
            assert!(
                matches!(LogPolarQuantizer::new(a, 8), Err(QuantizerError::StepRadius { a: got }) if got.to_bits() == a.to_bits()),
                "a = {a}"
            );
        }
        assert!(matches!(
            LogPolarQuantizer::new(1.5, 1),
            Err(QuantizerError::Sectors { m: 1 })
        ));
        let q = LogPolarQuantizer::new(1.5, 2).expect("the smallest valid M");
        assert_eq!((q.step_radius(), q.sectors()), (1.5, 2));
    }

    #[test]
    fn omega_is_validated_in_the_open_interval() {
        assert!(Omega::new(0.5).is_err());
        assert!(Omega::new(0.75).is_err());
        assert!(Omega::new(f64::NAN).is_err());
        assert_eq!(Omega::new(0.6).map(Omega::get), Ok(0.6));
    }

    #[test]
    fn wrapping_keeps_angles_in_range_and_moves_them_by_whole_turns_only() {
        use std::f64::consts::PI;
        // Two-sided: each result equals the expected angle (a wrap returning 0 fails).
        for (theta, pm, zero_2pi) in [
            (0.1, 0.1, 0.1),
            (-0.1, -0.1, TAU - 0.1),
            (0.1 + TAU, 0.1, 0.1),
            (-0.1 - 3.0 * TAU, -0.1, TAU - 0.1),
            (3.0, 3.0, 3.0),
            (-3.0, -3.0, TAU - 3.0),
            (PI, -PI, PI),
            (-PI, -PI, PI),
        ] {
            let (a, b) = (wrap_pm_pi(theta), wrap_0_2pi(theta));
            assert!(
                (a - pm).abs() < 1e-12,
                "wrap_pm_pi({theta}) = {a}, expected {pm}"
            );
            assert!(
                (b - zero_2pi).abs() < 1e-12,
                "wrap_0_2pi({theta}) = {b}, expected {zero_2pi}"
            );
        }
        // rem_euclid rounds -1e-18 up to TAU itself; the wrap returns 0 instead.
        assert_eq!(wrap_0_2pi(-1e-18), 0.0);
        assert_eq!(wrap_pm_pi(-1e-18), 0.0);
    }

    #[test]
    fn round_half_away_is_odd() {
        for x in [0.5, 1.5, 2.5, 0.49, 3.7] {
            assert_eq!(round_half_away(-x), -round_half_away(x));
        }
    }

    #[test]
    fn cell_value_round_trips() -> Result<(), QuantizeError> {
        let q = LogPolarQuantizer::new(1.3, 12).map_err(|_| QuantizeError::Radius { r: 0.0 })?;
        for k in -10..10 {
            for s in 0..12 {
                let c = Cell::new(k, s);
                assert_eq!(q.cell(q.value(c))?, c);
                let (x, y) = q.cartesian(c);
                assert_eq!(q.cell_of_cartesian(x, y)?, c);
            }
        }
        Ok(())
    }

    #[test]
    fn unquantizable_values_are_errors() -> Result<(), QuantizerError> {
        let q = LogPolarQuantizer::new(1.3, 12)?;
        assert!(q.radial_index(0.0).is_err());
        assert!(q.radial_index(-1.0).is_err());
        assert!(q.radial_index(f64::NAN).is_err());
        assert!(q.angular_index(f64::INFINITY).is_err());
        Ok(())
    }

    #[test]
    fn shortest_arc_normalisation_lies_in_minus_half_to_half() {
        for m in 2..10u32 {
            for d in -20..20i64 {
                let n = AngleUpdate::ShortestArc.normalize(d, m);
                assert!(
                    2 * n >= -(m as i64) && 2 * n < m as i64,
                    "d={d} m={m} n={n}"
                );
                assert_eq!((n - d).rem_euclid(m as i64), 0);
                let p = AngleUpdate::Paper.normalize(d, m);
                assert!((0..m as i64).contains(&p));
            }
        }
    }
}
