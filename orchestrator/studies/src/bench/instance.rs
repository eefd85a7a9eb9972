//! The scaling rule: the base scenario with `N` followers, and the two distributions of the
//! initial index errors.
//!
//! **Formation.** The scenario file is re-read with `swarm.followers = N`; everything else is
//! kept, so the shape (`line`, `v`, `circle`) is laid out by the scenario's own rule with the
//! same spacing, heading and quantizer. An `explicit` list of targets is repeated cyclically
//! (follower `i` gets target `(i - 1) mod L`). The scenario's `[initial]` table is replaced:
//! the bench draws the initial state of every trial itself.
//!
//! **`inside` (Theorems 1 and 2 hold).** With `S_0 = (lo, hi)` the open interval of Theorem 2,
//! `w = min(-lo, hi) - 1` is the largest `w` with `[-w, w]` inside `S_0`. The radial errors are
//! i.i.d. uniform on the integers of `[-w, w]` conditioned on `Σ z_r = 0` (Theorem 1); the
//! angular errors are lifted integers i.i.d. uniform on `[-v, v]`, `v = ceil(M/4) - 1`,
//! conditioned on sum 0, taken mod `M` (the sound angular condition of docs/model.md §2: a lift in
//! a window narrower than `M/2` with sum 0). With `angle_update = "paper"` the angular errors
//! are 0 (the only angular state known to be safe for that update). The conditioning is exact:
//! draw `N - 1` values, set the last to minus their sum, and start again unless it lies in the
//! window; so every zero-sum tuple of the window is equally likely.
//!
//! **`outside` (neither theorem's condition is imposed).** Radial errors i.i.d. uniform on
//! `[-W, W]` with `W = hi - lo` (most followers start outside `S_0`, and `Σ z_r ≠ 0` in
//! general), angular errors i.i.d. uniform on `0..M`.

use controller::theorems::{CheckInput, CheckReport, Theorem3, Verdict, check};
use controller::{AngleUpdate, Cell, ZState, ZSystem};
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::Serialize;
use std::path::{Path, PathBuf};
use swarm_scenario::{DEFAULT_ORIGIN, DEFAULT_SCENARIO_TOML, Scenario, ScenarioError};

/// Which initial-state distribution a row uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Variant {
    /// Inside Theorems 1 and 2 (zero sums, inside `S_0`, sound angular lift).
    Inside,
    /// Outside them (wide radial errors without zero sum, arbitrary angles).
    Outside,
}

impl Variant {
    /// `inside` or `outside`.
    pub fn name(self) -> &'static str {
        match self {
            Variant::Inside => "inside",
            Variant::Outside => "outside",
        }
    }

    fn index(self) -> u64 {
        match self {
            Variant::Inside => 0,
            Variant::Outside => 1,
        }
    }
}

/// Why a scenario with `N` followers could not be built.
#[derive(Debug, thiserror::Error)]
pub enum ScaleError {
    /// The base scenario itself is invalid, or the scaled one is.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The base scenario's text could not be rewritten.
    #[error("{origin}: cannot build a scenario with {followers} followers: {reason}")]
    Rule {
        /// Where the base scenario came from: its path, or the embedded default's name.
        origin: String,
        /// The requested `N`.
        followers: usize,
        /// What went wrong.
        reason: String,
    },
    /// The `inside` distribution does not exist for this instance.
    #[error(
        "{origin} with {followers} followers: no initial state inside Theorems 1 and 2 can be drawn: {reason}"
    )]
    NoInside {
        /// Where the base scenario came from: its path, or the embedded default's name.
        origin: String,
        /// `N`.
        followers: usize,
        /// The reason (from the theorem checks).
        reason: String,
    },
}

/// The base scenario's text, from which a scenario with any `N` is built.
#[derive(Debug, Clone)]
pub struct ScenarioSource {
    text: String,
    origin: String,
    base_dir: PathBuf,
    /// The base scenario as validated.
    pub base: Scenario,
}

impl ScenarioSource {
    /// Reads `path` (or the embedded default scenario) and validates it.
    pub fn load(path: Option<&Path>) -> Result<Self, ScaleError> {
        Self::load_with(path, &[])
    }

    /// [`ScenarioSource::load`] with `--set` overrides applied before validation (and to every
    /// scaled scenario).
    pub fn load_with(path: Option<&Path>, overrides: &[String]) -> Result<Self, ScaleError> {
        let base = Scenario::load_with(path, overrides)?;
        let (text, origin, base_dir) = match path {
            Some(p) => {
                let text = std::fs::read_to_string(p).map_err(|source| ScenarioError::Read {
                    path: p.to_path_buf(),
                    source,
                })?;
                let dir = p
                    .parent()
                    .filter(|d| !d.as_os_str().is_empty())
                    .map(Path::to_path_buf)
                    .unwrap_or_else(|| PathBuf::from("."));
                (text, p.display().to_string(), dir)
            }
            None => (
                DEFAULT_SCENARIO_TOML.to_string(),
                DEFAULT_ORIGIN.to_string(),
                PathBuf::from("."),
            ),
        };
        let text = if overrides.is_empty() {
            text
        } else {
            let parsed = overrides
                .iter()
                .map(|o| swarm_scenario::overrides::Override::parse(o))
                .collect::<Result<Vec<_>, _>>()?;
            swarm_scenario::overrides::apply(&text, &origin, &parsed)?
        };
        Ok(Self {
            text,
            origin,
            base_dir,
            base,
        })
    }

    /// Where the base scenario came from.
    pub fn origin(&self) -> &str {
        &self.origin
    }

    /// The base scenario with `n` followers (see the module docs for the rule).
    pub fn with_followers(&self, n: usize) -> Result<Scenario, ScaleError> {
        let rule = |reason: String| ScaleError::Rule {
            origin: self.origin.clone(),
            followers: n,
            reason,
        };
        let mut doc: toml::Table = toml::from_str(&self.text).map_err(|e| rule(e.to_string()))?;
        let n_i64 = i64::try_from(n).map_err(|e| rule(e.to_string()))?;
        table(&mut doc, "swarm").insert("followers".into(), toml::Value::Integer(n_i64));
        let formation = table(&mut doc, "formation");
        if let Some(toml::Value::Array(given)) = formation.get("targets").cloned() {
            if given.is_empty() {
                return Err(rule("formation.targets is empty".into()));
            }
            let tiled: Vec<toml::Value> = (0..n).map(|i| given[i % given.len()].clone()).collect();
            formation.insert("targets".into(), toml::Value::Array(tiled));
        }
        let mut initial = toml::Table::new();
        initial.insert("kind".into(), toml::Value::String("random".into()));
        doc.insert("initial".into(), toml::Value::Table(initial));
        for (section, key) in [("perception", "file"), ("environment", "image")] {
            if let Some(toml::Value::Table(t)) = doc.get_mut(section)
                && let Some(toml::Value::String(p)) = t.get(key).cloned()
            {
                let abs = self.base_dir.join(&p);
                let abs = std::path::absolute(&abs).unwrap_or(abs);
                t.insert(key.into(), toml::Value::String(abs.display().to_string()));
            }
        }
        let text = toml::to_string(&doc).map_err(|e| rule(e.to_string()))?;
        let origin = format!("{} scaled to {n} followers", self.origin);
        Ok(Scenario::from_toml_str(&text, &origin)?)
    }
}

fn table<'a>(doc: &'a mut toml::Table, key: &str) -> &'a mut toml::Table {
    let entry = doc
        .entry(key)
        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    if !entry.is_table() {
        *entry = toml::Value::Table(toml::Table::new());
    }
    match entry {
        toml::Value::Table(t) => t,
        _ => unreachable!("replaced by a table just above"),
    }
}

/// One swarm size: its scenario, the z-system and the windows of the two distributions.
#[derive(Debug, Clone)]
pub struct Instance {
    /// `N`.
    pub followers: usize,
    /// The scenario with `N` followers.
    pub scenario: Scenario,
    /// Target cells.
    pub targets: Vec<Cell>,
    /// The z-system.
    pub system: ZSystem,
    /// Theorem 2's open interval `S_0 = (lo, hi)` of radial errors.
    pub s0: (i64, i64),
    /// `inside`: radial errors in `[-w, w]`.
    pub radial_window: i64,
    /// `inside`: lifted angular errors in `[-v, v]`.
    pub angular_window: i64,
    /// `outside`: radial errors in `[-W, W]`.
    pub outside_radial_window: i64,
    /// Theorem 3 for this instance (`applies` as for an `inside` draw).
    pub theorem3: Theorem3,
}

impl Instance {
    /// Builds the instance with `n` followers.
    pub fn new(source: &ScenarioSource, n: usize) -> Result<Self, ScaleError> {
        let scenario = source.with_followers(n)?;
        let targets = scenario.target_cells();
        let system = ZSystem::new(
            scenario.omega,
            scenario.angle_update,
            scenario.quantizer.sectors(),
        );
        let zero = ZState {
            radial: vec![0; n],
            angular: vec![0; n],
        };
        let mut inst = Self {
            followers: n,
            targets,
            system,
            s0: (0, 0),
            radial_window: 0,
            angular_window: 0,
            outside_radial_window: 0,
            theorem3: Theorem3::new(0, 0, n),
            scenario,
        };
        let at_target = inst.check(&zero);
        let no_inside = |reason: String| ScaleError::NoInside {
            origin: source.origin.clone(),
            followers: n,
            reason,
        };
        if at_target.verdict != Verdict::Guaranteed {
            return Err(no_inside(at_target.reasons.join("; ")));
        }
        let (lo, hi) = at_target.s0_interval;
        inst.s0 = (lo, hi);
        inst.radial_window = (-lo).min(hi) - 1;
        if inst.radial_window < 0 {
            return Err(no_inside(format!("S_0 = ({lo}, {hi}) does not contain 0")));
        }
        inst.angular_window = match inst.system.update {
            AngleUpdate::ShortestArc => (i64::from(inst.system.sectors) + 3) / 4 - 1,
            AngleUpdate::Paper => 0,
        };
        inst.outside_radial_window = (hi - lo).max(1);
        inst.theorem3 = at_target.theorem3;
        Ok(inst)
    }

    /// The theorem checks of the initial errors `z` on this instance, on cells only: the
    /// convergence guarantee (and Theorem 3) that the z-system studies (`simulate`, `exact`)
    /// measure, where nothing flies.
    pub fn check(&self, z: &ZState) -> CheckReport {
        self.check_with(z, false)
    }

    /// [`Instance::check`] with the motion the runtime flies (`launch` studies): the verdict of
    /// `swarm check` for this initial state.
    pub fn check_flown(&self, z: &ZState) -> CheckReport {
        self.check_with(z, true)
    }

    fn check_with(&self, z: &ZState, flown: bool) -> CheckReport {
        let cells = z.to_cells(&self.scenario.quantizer, &self.targets);
        let displacements: Vec<f64> = self
            .scenario
            .formation
            .targets
            .iter()
            .map(|t| t.displacement_m)
            .collect();
        check(&CheckInput {
            quantizer: self.scenario.quantizer,
            omega: self.scenario.omega,
            update: self.scenario.angle_update,
            d_min: self.scenario.safety.d_min,
            d_max: self.scenario.safety.d_max,
            targets: &self.targets,
            initial: &cells,
            snap_displacements_m: &displacements,
            flight: flown.then(|| self.scenario.flight_spec(self.scenario.run.schedule, &[])),
        })
    }

    /// Draws the initial errors of one trial from the variant's distribution, reproducibly
    /// from the trial's seed (on a stream separate from the pair choices).
    pub fn draw(&self, variant: Variant, trial_seed: u64) -> ZState {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(trial_seed ^ 0x6265_6e63_685f_7a30);
        let n = self.followers;
        let m = self.system.sectors;
        match variant {
            Variant::Inside => {
                let radial = zero_sum_uniform(&mut rng, n, self.radial_window);
                let angular = zero_sum_uniform(&mut rng, n, self.angular_window)
                    .into_iter()
                    .map(|v| v.rem_euclid(i64::from(m)) as u32)
                    .collect();
                ZState { radial, angular }
            }
            Variant::Outside => {
                let w = self.outside_radial_window;
                let radial = (0..n).map(|_| rng.random_range(-w..=w)).collect();
                let angular = (0..n).map(|_| rng.random_range(0..m)).collect();
                ZState { radial, angular }
            }
        }
    }
}

/// The seed of row `(n, variant)`: every trial seed of that row derives from it.
pub fn row_seed(seed: u64, n: usize, variant: Variant) -> u64 {
    controller::trial_seed(seed, n * 2 + variant.index() as usize)
}

/// `n` integers, uniform over the tuples in `[-w, w]^n` whose sum is 0.
pub fn zero_sum_uniform(rng: &mut Xoshiro256PlusPlus, n: usize, w: i64) -> Vec<i64> {
    if w <= 0 || n == 0 {
        return vec![0; n];
    }
    let mut z = vec![0i64; n];
    loop {
        let mut sum = 0i64;
        for v in z.iter_mut().take(n - 1) {
            *v = rng.random_range(-w..=w);
            sum += *v;
        }
        if sum.abs() <= w {
            z[n - 1] = -sum;
            return z;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_scenario_scales_to_any_size_with_the_same_shape_and_quantizer()
    -> Result<(), ScaleError> {
        let src = ScenarioSource::load(None)?;
        for n in [2, 3, 17, 300] {
            let s = src.with_followers(n)?;
            assert_eq!(s.swarm.followers, n);
            assert_eq!(s.formation.targets.len(), n);
            assert_eq!(s.quantizer, src.base.quantizer);
            assert_eq!(s.formation.shape, src.base.formation.shape);
            // A line: every follower has the same target as in the base scenario.
            assert!(
                s.target_cells()
                    .iter()
                    .all(|c| *c == src.base.target_cells()[0])
            );
        }
        Ok(())
    }

    #[test]
    fn inside_draws_satisfy_theorems_1_and_2_and_outside_draws_mostly_do_not()
    -> Result<(), ScaleError> {
        let src = ScenarioSource::load(None)?;
        let inst = Instance::new(&src, 12)?;
        let mut outside_guaranteed = 0;
        for t in 0..200 {
            let z = inst.draw(Variant::Inside, t);
            assert_eq!(z.radial.iter().sum::<i64>(), 0);
            let r = inst.check(&z);
            // Theorems 1 and 2 and the angular condition (the flown motion is a further
            // condition of the verdict: docs/model.md §7).
            for id in [
                "theorem1_radial",
                "angular_sound",
                "theorem2_s0",
                "remark1_nonempty",
            ] {
                assert!(
                    r.get(id).is_some_and(|t| t.holds),
                    "{z:?}: {id}: {:?}",
                    r.reasons
                );
            }
            let o = inst.draw(Variant::Outside, t);
            if inst.check(&o).verdict == Verdict::Guaranteed {
                outside_guaranteed += 1;
            }
        }
        assert!(outside_guaranteed < 10, "{outside_guaranteed}");
        Ok(())
    }

    #[test]
    fn zero_sum_draws_cover_every_zero_sum_tuple_about_equally_often() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
        let mut counts = std::collections::HashMap::new();
        for _ in 0..70_000 {
            *counts
                .entry(zero_sum_uniform(&mut rng, 3, 1))
                .or_insert(0u32) += 1;
        }
        // The zero-sum tuples of {-1, 0, 1}^3: 7 of them.
        // Each count is Binomial(70 000, 1/7): mean 10 000, σ = 92.6. The bound is 4.5 σ
        // (417); a tuple drawn 8 % too often or too rarely (800) fails.
        assert_eq!(counts.len(), 7);
        for c in counts.values() {
            assert!(c.abs_diff(10_000) < 417, "{counts:?}");
        }
    }

    #[test]
    fn an_explicit_target_list_is_repeated_cyclically() -> Result<(), ScaleError> {
        let dir = tempfile::tempdir().map_err(|source| ScenarioError::Read {
            path: PathBuf::from("tempdir"),
            source,
        })?;
        let path = dir.path().join("x.toml");
        std::fs::write(
            &path,
            "[swarm]\nfollowers = 2\n[formation]\nshape = \"explicit\"\ntargets = [{ k = 7, s = 0 }, { k = 8, s = 2 }]\n",
        )
        .map_err(|source| ScenarioError::Read {
            path: path.clone(),
            source,
        })?;
        let src = ScenarioSource::load(Some(&path))?;
        let s = src.with_followers(5)?;
        let ks: Vec<i32> = s.target_cells().iter().map(|c| c.k).collect();
        assert_eq!(ks, vec![7, 8, 7, 8, 7]);
        Ok(())
    }
}
