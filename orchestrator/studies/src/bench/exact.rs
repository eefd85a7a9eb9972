//! The exact expected number of steps of the `inside` distribution, by the controller's
//! verifier: the initial state is uniform over the zero-sum tuples of the radial window times
//! the zero-sum tuples of the angular window (see [`super::instance`](crate::bench::instance)), so
//! `E[T] = mean over those initial states of the verifier's exact `E[T | z]`.

use super::instance::Instance;
use controller::verify::{VerifyError, VerifyProblem, verify};
use controller::{AngleUpdate, ZState};
use serde::Serialize;

/// The verifier's exact `E[T]` of one instance under the `inside` distribution.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Exact {
    /// `E[T]` over the `inside` distribution, gossip steps.
    pub mean_steps: f64,
    /// Number of initial states averaged (each equally likely).
    pub initial_states: usize,
    /// Reachable states the verifier explored.
    pub states: usize,
}

/// Why the exact value was not computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ExactError {
    /// Too many initial states for the limit.
    #[error(
        "{followers} followers: {states} initial states (radial {radial} × angular {angular}) exceed the exact limit of {limit}"
    )]
    TooLarge {
        /// `N`.
        followers: usize,
        /// Radial zero-sum tuples.
        radial: u128,
        /// Angular zero-sum tuples.
        angular: u128,
        /// Their product.
        states: u128,
        /// Most initial states allowed (`--exact-max-states`).
        limit: usize,
    },
    /// The verifier refused or failed.
    #[error("{followers} followers: the verifier failed")]
    Verify {
        /// `N`.
        followers: usize,
        /// Why the verifier gave up (state space over its limit, solver tolerance not reached, …).
        #[source]
        source: VerifyError,
    },
    /// Some initial state does not converge almost surely (the expectation is infinite).
    #[error(
        "{followers} followers: the initial state {state:?} does not converge almost surely, so E[T] is infinite"
    )]
    Infinite {
        /// `N`.
        followers: usize,
        /// The first initial state whose expected steps the verifier reports as infinite.
        state: ZState,
    },
}

/// Number of tuples in `[-w, w]^n` with sum 0 (saturating).
pub fn zero_sum_count(n: usize, w: i64) -> u128 {
    if w <= 0 {
        return 1;
    }
    let w = w as usize;
    // counts[s] = tuples with sum s - offset.
    let mut counts = vec![1u128];
    for _ in 0..n {
        let mut next = vec![0u128; counts.len() + 2 * w];
        for (s, &c) in counts.iter().enumerate() {
            if c == 0 {
                continue;
            }
            for d in 0..=2 * w {
                next[s + d] = next[s + d].saturating_add(c);
            }
        }
        counts = next;
    }
    counts[n * w]
}

/// Every tuple in `[-w, w]^n` with sum 0.
pub fn zero_sum_tuples(n: usize, w: i64) -> Vec<Vec<i64>> {
    fn rec(n: usize, w: i64, prefix: &mut Vec<i64>, sum: i64, out: &mut Vec<Vec<i64>>) {
        let left = (n - prefix.len()) as i64;
        if left == 0 {
            if sum == 0 {
                out.push(prefix.clone());
            }
            return;
        }
        for v in -w..=w {
            let s = sum + v;
            // The remaining left - 1 entries can move the sum by at most (left - 1) · w.
            if s.abs() <= (left - 1) * w {
                prefix.push(v);
                rec(n, w, prefix, s, out);
                prefix.pop();
            }
        }
    }
    let mut out = Vec::new();
    rec(n, w.max(0), &mut Vec::with_capacity(n), 0, &mut out);
    out
}

/// The exact `E[T]` of the `inside` distribution of `inst`, when its initial states number at
/// most `limit`.
pub fn exact_inside(inst: &Instance, limit: usize) -> Result<Exact, ExactError> {
    let n = inst.followers;
    let radial = zero_sum_count(n, inst.radial_window);
    let angular = zero_sum_count(n, inst.angular_window);
    let states = radial.saturating_mul(angular);
    if states > limit as u128 {
        return Err(ExactError::TooLarge {
            followers: n,
            radial,
            angular,
            states,
            limit,
        });
    }
    let m = i64::from(inst.system.sectors);
    let rs = zero_sum_tuples(n, inst.radial_window);
    let as_: Vec<Vec<u32>> = zero_sum_tuples(n, inst.angular_window)
        .into_iter()
        .map(|t| t.into_iter().map(|v| v.rem_euclid(m) as u32).collect())
        .collect();
    let mut initial = Vec::with_capacity(rs.len() * as_.len());
    for r in &rs {
        for a in &as_ {
            initial.push(ZState {
                radial: r.clone(),
                angular: a.clone(),
            });
        }
    }
    debug_assert!(inst.system.update == AngleUpdate::ShortestArc || inst.angular_window == 0);
    let report = verify(&VerifyProblem {
        system: inst.system,
        quantizer: inst.scenario.quantizer,
        d_min: inst.scenario.safety.d_min,
        d_max: inst.scenario.safety.d_max,
        targets: &inst.targets,
        initial,
        // The reachable set of the window equals the initial set; leave head room.
        max_states: limit.saturating_mul(2).max(16),
        schedule: Default::default(),
        // The expected steps of the z-system: the motion plays no part.
        motion: None,
    })
    .map_err(|source| ExactError::Verify {
        followers: n,
        source,
    })?;
    let mut sum = 0.0;
    for v in &report.per_initial {
        match v.expected_steps {
            Some(e) => sum += e,
            None => {
                return Err(ExactError::Infinite {
                    followers: n,
                    state: v.state.clone(),
                });
            }
        }
    }
    Ok(Exact {
        mean_steps: sum / report.per_initial.len() as f64,
        initial_states: report.per_initial.len(),
        states: report.states,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bench::instance::ScenarioSource;

    #[test]
    fn the_count_of_zero_sum_tuples_matches_the_enumeration() {
        for n in 1..6 {
            for w in 0..4 {
                assert_eq!(
                    zero_sum_count(n, w),
                    zero_sum_tuples(n, w).len() as u128,
                    "n {n} w {w}"
                );
            }
        }
        assert_eq!(zero_sum_count(2, 3), 7);
        assert!(
            zero_sum_tuples(4, 2)
                .iter()
                .all(|t| t.iter().sum::<i64>() == 0)
        );
    }

    #[test]
    fn two_followers_have_the_expectation_computed_by_hand()
    -> Result<(), Box<dyn std::error::Error>> {
        // N = 2 has one pair, so the run is deterministic. With ω = 0.6, (z, -z) becomes
        // (0, 0) in one step for |z| in 1..=2, and in two for |z| = 3 (via (∓1, ±1)).
        // Per coordinate: 0 steps w.p. 1/7, 1 w.p. 4/7, 2 w.p. 2/7; T is the larger of the
        // two, so E[T] = P(T >= 1) + P(T >= 2) = 48/49 + 24/49 = 72/49.
        let src = ScenarioSource::load(None)?;
        let inst = Instance::new(&src, 2)?;
        assert_eq!((inst.radial_window, inst.angular_window), (3, 3));
        let e = exact_inside(&inst, 1_000_000)?;
        assert_eq!(e.initial_states, 7 * 7);
        assert!(
            (e.mean_steps - 72.0 / 49.0).abs() < 1e-9,
            "{}",
            e.mean_steps
        );
        Ok(())
    }

    #[test]
    fn a_too_large_instance_is_refused_with_its_size() -> Result<(), Box<dyn std::error::Error>> {
        let src = ScenarioSource::load(None)?;
        let inst = Instance::new(&src, 9)?;
        let err = exact_inside(&inst, 1000).err().ok_or("expected an error")?;
        assert!(
            err.to_string().contains("exceed the exact limit of 1000"),
            "{err}"
        );
        Ok(())
    }
}
