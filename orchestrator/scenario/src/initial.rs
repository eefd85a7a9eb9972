//! `[initial]`: the followers' initial relative positions, as cells: random index errors inside
//! `S_0`, listed errors or positions, or the targets perturbed by Gaussian noise.

use super::formation::Formation;
use super::keys::Keys;
use super::raw::RawInitial;
use super::{Safety, ScenarioError};
use controller::{Cell, LogPolarQuantizer, Polar};
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use rand_xoshiro::Xoshiro256PlusPlus;

/// How the initial state was given.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum InitialKind {
    /// Random index errors inside `S_0`, reproducible from the seed.
    Random,
    /// Listed index errors or positions.
    Explicit,
    /// The target perturbed by Gaussian noise (metres), reproducible from the seed.
    Perturbed,
}

impl InitialKind {
    /// Every kind, in the order error messages list them.
    pub const ALL: [InitialKind; 3] = [
        InitialKind::Random,
        InitialKind::Explicit,
        InitialKind::Perturbed,
    ];

    /// The name in scenario files.
    pub fn name(self) -> &'static str {
        match self {
            InitialKind::Random => "random",
            InitialKind::Explicit => "explicit",
            InitialKind::Perturbed => "perturbed",
        }
    }
}

/// `[initial]`: the initial relative positions, as cells.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Initial {
    /// How it was given.
    pub kind: InitialKind,
    /// Initial cells, one per follower.
    pub cells: Vec<Cell>,
    /// Initial positions when given as polar values (explicit positions, perturbed).
    pub positions: Option<Vec<Polar>>,
}

/// Reads `[initial]` against the formation's targets; `seed` makes the random kinds
/// reproducible.
pub(super) fn initial(
    keys: &Keys<'_>,
    r: RawInitial,
    q: &LogPolarQuantizer,
    formation: &Formation,
    safety: Safety,
    seed: u64,
) -> Result<Initial, ScenarioError> {
    let explicit_given = r.z_radial.is_some() || r.z_angular.is_some() || r.positions.is_some();
    let default_kind = if explicit_given {
        InitialKind::Explicit
    } else {
        InitialKind::Random
    };
    let kind = keys.choice(
        "initial.kind",
        r.kind.as_deref(),
        default_kind,
        &InitialKind::ALL,
        InitialKind::name,
    )?;
    reject_keys_of_other_kinds(keys, &r, kind)?;
    // A separate stream from the seed, so that runtime draws do not shift the initial state.
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ 0x1a17_1a17_5eed_0001);
    match kind {
        InitialKind::Random => random(keys, &r, q, formation, safety, &mut rng),
        InitialKind::Explicit => explicit(keys, &r, q, formation),
        InitialKind::Perturbed => perturbed(keys, &r, q, formation, &mut rng),
    }
}

/// Keys that belong to another kind are errors, not silently ignored.
fn reject_keys_of_other_kinds(
    keys: &Keys<'_>,
    r: &RawInitial,
    kind: InitialKind,
) -> Result<(), ScenarioError> {
    let only = |key: &str, present: bool, for_kind: InitialKind| -> Result<(), ScenarioError> {
        if present && kind != for_kind {
            Err(keys.err(
                &format!("initial.{key}"),
                "(set)",
                &format!(
                    "no {key} unless initial.kind = \"{}\" (kind is \"{}\")",
                    for_kind.name(),
                    kind.name()
                ),
            ))
        } else {
            Ok(())
        }
    };
    only("z_radial", r.z_radial.is_some(), InitialKind::Explicit)?;
    only("z_angular", r.z_angular.is_some(), InitialKind::Explicit)?;
    only("positions", r.positions.is_some(), InitialKind::Explicit)?;
    only(
        "radial_spread",
        r.radial_spread.is_some(),
        InitialKind::Random,
    )?;
    only(
        "angular_spread",
        r.angular_spread.is_some(),
        InitialKind::Random,
    )?;
    only("zero_sum", r.zero_sum.is_some(), InitialKind::Random)?;
    only("sigma_m", r.sigma_m.is_some(), InitialKind::Perturbed)
}

/// Random index errors: radial ones inside `S_0` (Theorem 2) when it is not empty, else within
/// `±radial_spread`; angular ones within `±angular_spread`; both summing to 0 with `zero_sum`.
fn random(
    keys: &Keys<'_>,
    r: &RawInitial,
    q: &LogPolarQuantizer,
    formation: &Formation,
    safety: Safety,
    rng: &mut Xoshiro256PlusPlus,
) -> Result<Initial, ScenarioError> {
    let n = formation.targets.len();
    let m = q.sectors();
    let spread = keys.int("initial.radial_spread", r.radial_spread, 2, 0..=1_000_000)?;
    let default_ang = ((i64::from(m) + 3) / 4 - 1).max(0);
    let ang = keys.int(
        "initial.angular_spread",
        r.angular_spread,
        default_ang,
        0..=i64::from(m),
    )?;
    let zero_sum = r.zero_sum.unwrap_or(true);
    let (lo_i, hi_i) = (
        q.radial_index(safety.d_min).unwrap_or(i32::MIN),
        q.radial_index(safety.d_max).unwrap_or(i32::MAX),
    );
    let targets = formation.targets.iter().map(|t| t.cell);
    let min_t = targets.clone().map(|c| c.k).min().unwrap_or(0);
    let max_t = targets.clone().map(|c| c.k).max().unwrap_or(0);
    let s0_lo = i64::from(lo_i) - i64::from(min_t) + 1;
    let s0_hi = i64::from(hi_i) - i64::from(max_t) - 1;
    let (mut lo, mut hi) = (s0_lo.max(-spread), s0_hi.min(spread));
    if lo > hi {
        (lo, hi) = (-spread, spread);
    }
    let zr = draw_balanced(rng, n, lo, hi, zero_sum);
    let za = draw_balanced(rng, n, -ang, ang, zero_sum);
    let cells = targets
        .zip(zr.iter().zip(&za))
        .map(|(t, (dr, da))| Cell::new(clamp_i32(i64::from(t.k) + dr), q.sector_add(t.s, *da)))
        .collect();
    Ok(Initial {
        kind: InitialKind::Random,
        cells,
        positions: None,
    })
}

/// Listed positions, or listed index errors (a missing list is all zeros).
fn explicit(
    keys: &Keys<'_>,
    r: &RawInitial,
    q: &LogPolarQuantizer,
    formation: &Formation,
) -> Result<Initial, ScenarioError> {
    let n = formation.targets.len();
    if let Some(pos) = &r.positions {
        if r.z_radial.is_some() || r.z_angular.is_some() {
            return Err(keys.err(
                "initial.positions",
                "(set)",
                "either positions or z_radial/z_angular, not both",
            ));
        }
        if pos.len() != n {
            return Err(keys.err(
                "initial.positions",
                format!("a list of {}", pos.len()),
                &format!("one position per follower (swarm.followers = {n})"),
            ));
        }
        let mut cells = Vec::with_capacity(n);
        let mut polars = Vec::with_capacity(n);
        for (i, p) in pos.iter().enumerate() {
            let (polar, cell) = keys.point(&format!("initial.positions[{i}]"), p, q)?;
            cells.push(cell);
            polars.push(polar);
        }
        return Ok(Initial {
            kind: InitialKind::Explicit,
            cells,
            positions: Some(polars),
        });
    }
    if r.z_radial.is_none() && r.z_angular.is_none() {
        return Err(keys.err(
            "initial",
            "kind = \"explicit\"",
            "z_radial and/or z_angular (index errors, one per follower) or positions",
        ));
    }
    let zr = r.z_radial.clone().unwrap_or_else(|| vec![0; n]);
    let za = r.z_angular.clone().unwrap_or_else(|| vec![0; n]);
    for (key, v) in [("initial.z_radial", &zr), ("initial.z_angular", &za)] {
        if v.len() != n {
            return Err(keys.err(
                key,
                format!("{v:?}"),
                &format!("one integer per follower (swarm.followers = {n})"),
            ));
        }
    }
    let mut cells = Vec::with_capacity(n);
    for (i, t) in formation.targets.iter().map(|t| t.cell).enumerate() {
        let k = i64::from(t.k) + zr[i];
        if k < i64::from(i32::MIN) || k > i64::from(i32::MAX) {
            return Err(keys.err(
                &format!("initial.z_radial[{i}]"),
                zr[i],
                "an index error within the i32 range of cells",
            ));
        }
        cells.push(Cell::new(k as i32, q.sector_add(t.s, za[i])));
    }
    Ok(Initial {
        kind: InitialKind::Explicit,
        cells,
        positions: None,
    })
}

/// The snapped targets moved by Gaussian noise of `sigma_m` metres on each axis.
fn perturbed(
    keys: &Keys<'_>,
    r: &RawInitial,
    q: &LogPolarQuantizer,
    formation: &Formation,
    rng: &mut Xoshiro256PlusPlus,
) -> Result<Initial, ScenarioError> {
    let n = formation.targets.len();
    let sigma = keys.num(
        "initial.sigma_m",
        r.sigma_m,
        0.5,
        |x| x >= 0.0,
        "a number >= 0 (metres)",
    )?;
    let normal =
        Normal::new(0.0, sigma).map_err(|e| keys.err("initial.sigma_m", sigma, &e.to_string()))?;
    let mut cells = Vec::with_capacity(n);
    let mut polars = Vec::with_capacity(n);
    for t in &formation.targets {
        let (x, y) = t.snapped.to_cartesian();
        let (x, y) = (x + normal.sample(rng), y + normal.sample(rng));
        let polar = Polar::from_cartesian(x, y);
        let cell = q.cell(polar).map_err(|e| {
            keys.err(
                "initial.sigma_m",
                sigma,
                &format!("a perturbation that keeps every position quantizable ({e})"),
            )
        })?;
        cells.push(cell);
        polars.push(polar);
    }
    Ok(Initial {
        kind: InitialKind::Perturbed,
        cells,
        positions: Some(polars),
    })
}

fn clamp_i32(v: i64) -> i32 {
    v.clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32
}

/// `n` integers uniform in `[lo, hi]`; with `zero_sum` (and `lo <= 0 <= hi`) adjusted one
/// unit at a time on random entries until their sum is 0, staying inside `[lo, hi]`.
fn draw_balanced(
    rng: &mut Xoshiro256PlusPlus,
    n: usize,
    lo: i64,
    hi: i64,
    zero_sum: bool,
) -> Vec<i64> {
    let mut z: Vec<i64> = (0..n).map(|_| rng.random_range(lo..=hi)).collect();
    if zero_sum && lo <= 0 && hi >= 0 && n > 0 {
        let mut sum: i64 = z.iter().sum();
        while sum != 0 {
            let i = rng.random_range(0..n);
            if sum > 0 && z[i] > lo {
                z[i] -= 1;
                sum -= 1;
            } else if sum < 0 && z[i] < hi {
                z[i] += 1;
                sum += 1;
            }
        }
    }
    z
}

#[cfg(test)]
mod tests {

    use crate::parse_test_scenario as parse;

    #[test]
    fn the_random_initial_state_is_reproducible_from_the_seed() {
        let a = parse("seed = 3").expect("valid");
        let b = parse("seed = 3").expect("valid");
        let c = parse("seed = 4").expect("valid");
        assert_eq!(a.initial.cells, b.initial.cells);
        assert_ne!(a.initial.cells, c.initial.cells);
    }

    #[test]
    fn negative_angular_errors_wrap_modulo_m() {
        let s = parse("[swarm]\nfollowers = 2\n[quantizer]\nsectors = 8\n[formation]\nshape = \"explicit\"\ntargets = [{ k = 0, s = 0 }, { k = 0, s = 0 }]\n[initial]\nz_angular = [1, -1]\n")
            .expect("valid");
        assert_eq!(s.z_angular(), vec![1, 7]);
    }
}
