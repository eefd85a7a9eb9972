//! The exact verifier for small swarms.
//!
//! From one or more initial z-states it explores every state reachable under every choice of
//! adjacent pair, then decides for each initial state:
//! - almost-sure convergence to the target under uniform random pair choice (iff the target can
//!   still be reached from every state reachable from it: a finite absorbing Markov chain),
//! - safety: every reachable radial cell's whole quantization region `[a^(k-½), a^(k+½)]` lies
//!   in `[d_min, d_max]` (up to `1e-9` in units of `log_a`),
//! - the exact expected number of gossip steps to reach the target, by solving the absorbing
//!   chain's linear system `(I - P) E = 1` strongly-connected component by component
//!   (dense elimination for small components, Gauss-Seidel for large ones).
//!
//! State spaces beyond [`VerifyProblem::max_states`] are refused with [`VerifyError::TooManyStates`].

use crate::flown::state_motions;
use crate::motion::{PathKind, Vec2};
use crate::quantizer::{Cell, LogPolarQuantizer};
use crate::schedule::{Schedule, parallel_sets};
use crate::zsystem::{ZState, ZSystem};
use serde::Serialize;
use std::collections::HashMap;

/// The [`VerifyProblem::max_states`] that `swarm verify` uses unless `--max-states` is given.
pub const DEFAULT_MAX_STATES: usize = 1_000_000;

/// What to verify.
#[derive(Debug, Clone)]
pub struct VerifyProblem<'a> {
    /// The z-system.
    pub system: ZSystem,
    /// The quantizer (for the safety regions).
    pub quantizer: LogPolarQuantizer,
    /// Minimum safe distance, metres.
    pub d_min: f64,
    /// Maximum safe distance, metres.
    pub d_max: f64,
    /// Target cells (their radial indices fix the safe error range of each follower).
    pub targets: &'a [Cell],
    /// Initial states (index errors), each of `targets.len()` followers.
    pub initial: Vec<ZState>,
    /// Refuse to explore more states than this.
    pub max_states: usize,
    /// Which pairs update per round: one uniform pair (`sequential`, the paper's chain), or a
    /// set drawn by [`crate::schedule::ParallelSampler`] with the probabilities of
    /// [`crate::schedule::parallel_sets`] (`parallel`).
    pub schedule: Schedule,
    /// The motion flown: with it, a state is also unsafe when a motion that starts in it
    /// brings two consecutive drones within `d_min` (or beyond `d_max`) or any two drones
    /// within `d_min` ([`crate::flown::state_motions`]); `None` decides on cells only.
    pub motion: Option<VerifyMotion<'a>>,
}

/// The motion the verifier flies between the cells of every transition.
#[derive(Debug, Clone, Copy)]
pub struct VerifyMotion<'a> {
    /// How a mover's relative position travels.
    pub path: PathKind,
    /// Per follower, the true initial position minus its initial cell's value (empty: 0).
    pub offsets: &'a [Vec2],
    /// Stop flying at the first state that starts an unsafe motion (`swarm check` needs one
    /// witness, not the statistics): the findings then cover the states flown until then.
    pub stop_at_first_unsafe: bool,
}

/// What the motions of the reachable states did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MotionFindings {
    /// Smallest distance of a follower to its predecessor over every reachable motion.
    pub closest_consecutive_m: f64,
    /// Largest such distance.
    pub farthest_consecutive_m: f64,
    /// Smallest distance of any two drones over every reachable motion.
    pub closest_any_m: f64,
    /// The two drones at `closest_any_m`.
    pub closest_any_pair: (usize, usize),
    /// Smallest distance of two drones that are not consecutive.
    pub closest_nonconsecutive_m: f64,
    /// The two drones at `closest_nonconsecutive_m`.
    pub closest_nonconsecutive_pair: (usize, usize),
    /// Reachable states from which a motion leaves the safe set.
    pub unsafe_states: usize,
    /// One of them, if any.
    pub example: Option<ZState>,
}

/// Why verification could not be done.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum VerifyError {
    /// The reachable state space exceeds [`VerifyProblem::max_states`].
    #[error(
        "the reachable state space exceeds the limit of {limit} states ({followers} followers, {explored} explored so far); the exact verifier is for small swarms: use `swarm simulate`, or fewer followers / smaller errors"
    )]
    TooManyStates {
        /// The problem's `max_states`.
        limit: usize,
        /// Number of followers `N` of the problem.
        followers: usize,
        /// States explored when the limit was hit.
        explored: usize,
    },
    /// The states cannot be packed into the verifier's 128-bit keys.
    #[error(
        "{followers} followers with radial errors spanning {radial_span} and {sectors} sectors need {bits} bits per state; the exact verifier handles at most 128"
    )]
    TooWide {
        /// Number of followers `N`; each adds its radial and angular bits to a state.
        followers: usize,
        /// Largest minus smallest radial error.
        radial_span: i64,
        /// Number of sectors `M`, which fixes the angular bits per follower.
        sectors: u32,
        /// Bits one packed state would need, over all followers.
        bits: u32,
    },
    /// Inconsistent input.
    #[error("verifier input: {0}")]
    Input(String),
    /// The iterative solver of the expected steps did not reach its tolerance.
    #[error(
        "the linear solver did not converge on a component of {size} states (relative change {change:e} after {sweeps} sweeps)"
    )]
    Solver {
        /// Number of states in the strongly connected component being solved.
        size: usize,
        /// Relative change of the last sweep, still above the tolerance.
        change: f64,
        /// Sweeps done before giving up.
        sweeps: usize,
    },
}

/// The verdict for one initial state of [`VerifyProblem::initial`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct InitialVerdict {
    /// The initial index errors this verdict is for, as given.
    pub state: ZState,
    /// Converges to the target with probability 1.
    pub converges: bool,
    /// Every state reachable from it is safe.
    pub safe: bool,
    /// Exact expected number of gossip steps to the target (`None` when it does not converge
    /// almost surely: the expectation is infinite).
    pub expected_steps: Option<f64>,
}

/// The verifier's result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VerifyReport {
    /// Number of reachable states explored.
    pub states: usize,
    /// Number of transitions (states × choices: pairs, or the parallel schedule's sets).
    pub transitions: usize,
    /// Every initial state converges almost surely.
    pub converges: bool,
    /// Every reachable state is safe.
    pub safe: bool,
    /// Expected steps (pair updates) from the first initial state (`None` if infinite).
    pub expected_steps: Option<f64>,
    /// Expected rounds from the first initial state under the `parallel` schedule (`None` if
    /// infinite, and absent under `sequential`, where a round is one step).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub expected_rounds: Option<f64>,
    /// Largest expected steps over the initial states (`None` if any is infinite).
    pub max_expected_steps: Option<f64>,
    /// The all-zero state is among the states reachable from the initial states.
    pub target_reachable: bool,
    /// Reachable states from which the target cannot be reached.
    pub stuck_states: usize,
    /// Reachable states with an unsafe cell.
    pub unsafe_states: usize,
    /// One reachable state that cannot reach the target, if any.
    pub example_stuck: Option<ZState>,
    /// One reachable unsafe state, if any.
    pub example_unsafe: Option<ZState>,
    /// Per initial state.
    pub per_initial: Vec<InitialVerdict>,
    /// The motions flown between the reachable cells (absent without [`VerifyProblem::motion`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub motion: Option<MotionFindings>,
}

struct Codec {
    n: usize,
    rmin: i64,
    rbits: u32,
    abits: u32,
}

impl Codec {
    fn encode(&self, radial: &[i64], angular: &[u32]) -> u128 {
        let mut key = 0u128;
        for (r, a) in radial.iter().zip(angular) {
            key = (key << self.rbits) | (r - self.rmin) as u128;
            key = (key << self.abits) | u128::from(*a);
        }
        key
    }

    fn decode(&self, mut key: u128, radial: &mut [i64], angular: &mut [u32]) {
        let rmask = (1u128 << self.rbits) - 1;
        let amask = (1u128 << self.abits) - 1;
        for i in (0..self.n).rev() {
            angular[i] = (key & amask) as u32;
            key >>= self.abits;
            radial[i] = (key & rmask) as i64 + self.rmin;
            key >>= self.rbits;
        }
    }
}

fn bits_for(count: u64) -> u32 {
    // Bits to hold values 0..count (count >= 1); at least 1.
    (64 - (count.saturating_sub(1)).leading_zeros()).max(1)
}

/// Explores and decides. See the module docs.
pub fn verify(problem: &VerifyProblem<'_>) -> Result<VerifyReport, VerifyError> {
    let n = problem.targets.len();
    if n < 2 {
        return Err(VerifyError::Input(format!(
            "{n} followers: expected at least 2"
        )));
    }
    if problem.initial.is_empty() {
        return Err(VerifyError::Input("no initial state".into()));
    }
    let m = problem.system.sectors;
    for s in &problem.initial {
        if s.radial.len() != n || s.angular.len() != n {
            return Err(VerifyError::Input(format!(
                "an initial state has {} radial and {} angular errors: expected {n} each",
                s.radial.len(),
                s.angular.len()
            )));
        }
        if s.angular.iter().any(|&a| a >= m) {
            return Err(VerifyError::Input(format!(
                "angular errors {:?}: expected residues in 0..{m}",
                s.angular
            )));
        }
    }
    // The radial window never widens, so every reachable value lies in [rmin, rmax].
    let rmin = problem
        .initial
        .iter()
        .flat_map(|s| s.radial.iter())
        .copied()
        .min()
        .unwrap_or(0);
    let rmax = problem
        .initial
        .iter()
        .flat_map(|s| s.radial.iter())
        .copied()
        .max()
        .unwrap_or(0);
    let span = rmax - rmin;
    let rbits = bits_for(span as u64 + 1);
    let abits = bits_for(u64::from(m));
    let total_bits = (rbits + abits) as usize * n;
    if span > (1 << 40) || total_bits > 128 {
        return Err(VerifyError::TooWide {
            followers: n,
            radial_span: span,
            sectors: m,
            bits: total_bits as u32,
        });
    }
    let codec = Codec {
        n,
        rmin,
        rbits,
        abits,
    };
    let pairs = n - 1;
    // The choices of one round: the pairs it updates, its probability and its cost in steps.
    let choices: Vec<(Vec<usize>, f64, f64)> = match problem.schedule {
        // Every async update is one pair's sequential step, and with gossips short against the
        // clocks the pairs tick uniformly: the embedded chain is the sequential one
        // (docs/model.md §5).
        Schedule::Sequential | Schedule::Async => (0..pairs)
            .map(|p| (vec![p], 1.0 / pairs as f64, 1.0))
            .collect(),
        Schedule::Parallel => {
            if pairs > 40 {
                return Err(VerifyError::TooManyStates {
                    limit: problem.max_states,
                    followers: n,
                    explored: 0,
                });
            }
            parallel_sets(pairs)
                .into_iter()
                .map(|(set, w)| {
                    let c = set.len() as f64;
                    (set, w, c)
                })
                .collect()
        }
    };
    let width = choices.len();
    let weights: Vec<f64> = choices.iter().map(|c| c.1).collect();

    // Explore.
    let mut keys: Vec<u128> = Vec::new();
    let mut ids: HashMap<u128, u32> = HashMap::new();
    let mut initial_ids = Vec::with_capacity(problem.initial.len());
    for s in &problem.initial {
        let key = codec.encode(&s.radial, &s.angular);
        let id = *ids.entry(key).or_insert_with(|| {
            keys.push(key);
            (keys.len() - 1) as u32
        });
        initial_ids.push(id);
    }
    let too_many = |explored: usize| VerifyError::TooManyStates {
        limit: problem.max_states,
        followers: n,
        explored,
    };
    if keys.len() > problem.max_states {
        return Err(too_many(keys.len()));
    }
    let mut succ: Vec<u32> = Vec::new();
    let mut radial = vec![0i64; n];
    let mut angular = vec![0u32; n];
    let (mut r2, mut a2) = (vec![0i64; n], vec![0u32; n]);
    let mut next = 0usize;
    while next < keys.len() {
        codec.decode(keys[next], &mut radial, &mut angular);
        for (set, _, _) in &choices {
            r2.copy_from_slice(&radial);
            a2.copy_from_slice(&angular);
            // The pairs of a set are PARALLEL_GAP apart: applying them one by one equals
            // applying them at once.
            for &p in set {
                crate::zsystem::radial_pair_step(problem.system.omega, &mut r2, p);
                crate::zsystem::angular_pair_step(
                    problem.system.omega,
                    problem.system.update,
                    m,
                    &mut a2,
                    p,
                );
            }
            let key = codec.encode(&r2, &a2);
            let id = match ids.get(&key) {
                Some(&id) => id,
                None => {
                    if keys.len() >= problem.max_states {
                        return Err(too_many(keys.len()));
                    }
                    keys.push(key);
                    let id = (keys.len() - 1) as u32;
                    ids.insert(key, id);
                    id
                }
            };
            succ.push(id);
        }
        next += 1;
    }
    drop(ids);
    let count = keys.len();
    let target_key = codec.encode(&vec![0; n], &vec![0; n]);
    let target = keys.iter().position(|&k| k == target_key);

    // Safety of each state.
    let ln_min = problem
        .quantizer
        .log_a(problem.d_min)
        .unwrap_or(f64::NEG_INFINITY);
    let ln_max = problem
        .quantizer
        .log_a(problem.d_max)
        .unwrap_or(f64::INFINITY);
    let kmin = (ln_min + 0.5 - 1e-9).ceil();
    let kmax = (ln_max - 0.5 + 1e-9).floor();
    let zrange: Vec<(f64, f64)> = problem
        .targets
        .iter()
        .map(|t| (kmin - f64::from(t.k), kmax - f64::from(t.k)))
        .collect();
    let mut unsafe_flag = vec![false; count];
    for (id, &key) in keys.iter().enumerate() {
        codec.decode(key, &mut radial, &mut angular);
        unsafe_flag[id] = radial
            .iter()
            .zip(&zrange)
            .any(|(&z, &(lo, hi))| (z as f64) < lo || (z as f64) > hi);
    }
    // Safety of the motions that start in each state.
    let motion = problem.motion.map(|mo| {
        let mut f = MotionFindings {
            closest_consecutive_m: f64::INFINITY,
            farthest_consecutive_m: 0.0,
            closest_any_m: f64::INFINITY,
            closest_any_pair: (0, 0),
            closest_nonconsecutive_m: f64::INFINITY,
            closest_nonconsecutive_pair: (0, 0),
            unsafe_states: 0,
            example: None,
        };
        let independent = problem.schedule == Schedule::Async;
        let (mut r2, mut a2) = (vec![0i64; n], vec![0u32; n]);
        for id in 0..count {
            codec.decode(keys[id], &mut radial, &mut angular);
            let before = ZState {
                radial: radial.clone(),
                angular: angular.clone(),
            }
            .to_cells(&problem.quantizer, problem.targets);
            let afters: Vec<Vec<Cell>> = (0..width)
                .map(|c| {
                    codec.decode(keys[succ[id * width + c] as usize], &mut r2, &mut a2);
                    ZState {
                        radial: r2.clone(),
                        angular: a2.clone(),
                    }
                    .to_cells(&problem.quantizer, problem.targets)
                })
                .collect();
            let moves: Vec<(&[usize], &[Cell])> = choices
                .iter()
                .zip(&afters)
                .map(|(c, a)| (c.0.as_slice(), a.as_slice()))
                .collect();
            let m = state_motions(
                &problem.quantizer,
                mo.path,
                mo.offsets,
                &before,
                &moves,
                independent,
            );
            f.closest_consecutive_m = f.closest_consecutive_m.min(m.min_consecutive);
            f.farthest_consecutive_m = f.farthest_consecutive_m.max(m.max_consecutive);
            if m.min_any < f.closest_any_m {
                f.closest_any_m = m.min_any;
                f.closest_any_pair = m.min_any_pair;
            }
            if m.min_nonconsecutive < f.closest_nonconsecutive_m {
                f.closest_nonconsecutive_m = m.min_nonconsecutive;
                f.closest_nonconsecutive_pair = m.min_nonconsecutive_pair;
            }
            let bad = m.min_consecutive <= problem.d_min
                || m.max_consecutive >= problem.d_max
                || m.min_any <= problem.d_min;
            if bad {
                f.unsafe_states += 1;
                unsafe_flag[id] = true;
                if f.example.is_none() {
                    f.example = Some(ZState {
                        radial: radial.clone(),
                        angular: angular.clone(),
                    });
                }
                if mo.stop_at_first_unsafe {
                    break;
                }
            }
        }
        f
    });

    // Reverse edges (CSR).
    let mut indeg = vec![0u32; count + 1];
    for &t in &succ {
        indeg[t as usize + 1] += 1;
    }
    for i in 0..count {
        indeg[i + 1] += indeg[i];
    }
    let mut fill = indeg.clone();
    let mut pred = vec![0u32; succ.len()];
    for (e, &t) in succ.iter().enumerate() {
        let s = (e / width) as u32;
        pred[fill[t as usize] as usize] = s;
        fill[t as usize] += 1;
    }
    let reverse_reach = |seeds: &[bool]| -> Vec<bool> {
        let mut mark = seeds.to_vec();
        let mut stack: Vec<u32> = (0..count as u32).filter(|&i| mark[i as usize]).collect();
        while let Some(v) = stack.pop() {
            let (a, b) = (indeg[v as usize] as usize, indeg[v as usize + 1] as usize);
            for &u in &pred[a..b] {
                if !mark[u as usize] {
                    mark[u as usize] = true;
                    stack.push(u);
                }
            }
        }
        mark
    };
    let mut seed = vec![false; count];
    if let Some(t) = target {
        seed[t] = true;
    }
    let reaches_target = reverse_reach(&seed);
    let stuck: Vec<bool> = reaches_target.iter().map(|r| !r).collect();
    let reaches_stuck = reverse_reach(&stuck);
    let reaches_unsafe = reverse_reach(&unsafe_flag);

    // Expected steps on the good set (closed under successors).
    let good: Vec<bool> = reaches_stuck.iter().map(|r| !r).collect();
    let step_costs: Vec<f64> = choices.iter().map(|c| c.2).collect();
    let expected = expected_steps(count, &weights, &step_costs, &succ, &good, target)?;
    let expected_rounds = match problem.schedule {
        Schedule::Sequential | Schedule::Async => None,
        Schedule::Parallel => {
            let ones = vec![1.0; width];
            let first = initial_ids[0] as usize;
            expected_steps(count, &weights, &ones, &succ, &good, target)?[first]
        }
    };

    let decode_state = |id: usize| {
        let (mut r, mut a) = (vec![0i64; n], vec![0u32; n]);
        codec.decode(keys[id], &mut r, &mut a);
        ZState {
            radial: r,
            angular: a,
        }
    };
    let per_initial: Vec<InitialVerdict> = initial_ids
        .iter()
        .zip(&problem.initial)
        .map(|(&id, s)| InitialVerdict {
            state: s.clone(),
            converges: good[id as usize],
            safe: !reaches_unsafe[id as usize],
            expected_steps: expected[id as usize],
        })
        .collect();
    let converges = per_initial.iter().all(|v| v.converges);
    let max_expected = per_initial
        .iter()
        .map(|v| v.expected_steps)
        .try_fold(0.0f64, |acc, e| e.map(|e| acc.max(e)));
    Ok(VerifyReport {
        states: count,
        transitions: succ.len(),
        converges,
        safe: !unsafe_flag.iter().any(|&u| u),
        expected_steps: per_initial.first().and_then(|v| v.expected_steps),
        expected_rounds,
        max_expected_steps: max_expected,
        target_reachable: target.is_some(),
        stuck_states: stuck.iter().filter(|&&s| s).count(),
        unsafe_states: unsafe_flag.iter().filter(|&&u| u).count(),
        example_stuck: stuck.iter().position(|&s| s).map(decode_state),
        example_unsafe: unsafe_flag.iter().position(|&u| u).map(decode_state),
        per_initial,
        motion,
    })
}

/// Solves `E[s] = Σ_c w_c (cost_c + E[succ_c(s)])`, `E[target] = 0`, on the states marked
/// `good` (a set closed under successors from which the target is reached almost surely), the
/// choices `c` of a round having probabilities `weights` (under `sequential` the pairs, each
/// `1/P`, each of cost 1).
fn expected_steps(
    count: usize,
    weights: &[f64],
    costs: &[f64],
    succ: &[u32],
    good: &[bool],
    target: Option<usize>,
) -> Result<Vec<Option<f64>>, VerifyError> {
    let mut e: Vec<Option<f64>> = vec![None; count];
    let Some(target) = target else { return Ok(e) };
    let pairs = weights.len();
    let sccs = tarjan(count, pairs, succ, good);
    // Σ w_c cost_c, exactly 1 when every cost is 1 (the sequential chain's 1).
    let mean_cost = if costs.iter().all(|&c| c == 1.0) {
        1.0
    } else {
        weights.iter().zip(costs).map(|(w, c)| w * c).sum()
    };
    let mut pos = vec![usize::MAX; count];
    for comp in sccs {
        if comp.len() == 1 && comp[0] as usize == target {
            e[target] = Some(0.0);
            continue;
        }
        for (i, &v) in comp.iter().enumerate() {
            pos[v as usize] = i;
        }
        let k = comp.len();
        let in_comp = |w: u32, pos: &[usize]| pos[w as usize] != usize::MAX;
        // Right-hand side: 1 + p Σ E[outside successors]; every successor outside the component
        // is already solved (Tarjan emits sinks first).
        let mut rhs = vec![mean_cost; k];
        for (i, &v) in comp.iter().enumerate() {
            let out = &succ[v as usize * pairs..(v as usize + 1) * pairs];
            for (&w, &p) in out.iter().zip(weights) {
                if !in_comp(w, &pos) {
                    rhs[i] += p * e[w as usize].unwrap_or(f64::NAN);
                }
            }
        }
        let x = if k <= 600 {
            let mut a = vec![0.0f64; k * k];
            for (i, &v) in comp.iter().enumerate() {
                a[i * k + i] += 1.0;
                let out = &succ[v as usize * pairs..(v as usize + 1) * pairs];
                for (&w, &p) in out.iter().zip(weights) {
                    if in_comp(w, &pos) {
                        a[i * k + pos[w as usize]] -= p;
                    }
                }
            }
            solve_dense(&mut a, &mut rhs, k)
        } else {
            gauss_seidel(&comp, weights, succ, &pos, &rhs)?
        };
        for (i, &v) in comp.iter().enumerate() {
            e[v as usize] = Some(x[i]);
            pos[v as usize] = usize::MAX;
        }
    }
    Ok(e)
}

fn solve_dense(a: &mut [f64], b: &mut [f64], k: usize) -> Vec<f64> {
    for col in 0..k {
        let piv = (col..k)
            .max_by(|&i, &j| a[i * k + col].abs().total_cmp(&a[j * k + col].abs()))
            .unwrap_or(col);
        if piv != col {
            for c in 0..k {
                a.swap(col * k + c, piv * k + c);
            }
            b.swap(col, piv);
        }
        let d = a[col * k + col];
        for row in col + 1..k {
            let f = a[row * k + col] / d;
            if f != 0.0 {
                for c in col..k {
                    a[row * k + c] -= f * a[col * k + c];
                }
                b[row] -= f * b[col];
            }
        }
    }
    let mut x = vec![0.0; k];
    for row in (0..k).rev() {
        let mut s = b[row];
        for c in row + 1..k {
            s -= a[row * k + c] * x[c];
        }
        x[row] = s / a[row * k + row];
    }
    x
}

fn gauss_seidel(
    comp: &[u32],
    weights: &[f64],
    succ: &[u32],
    pos: &[usize],
    rhs: &[f64],
) -> Result<Vec<f64>, VerifyError> {
    let pairs = weights.len();
    let k = comp.len();
    let mut x = vec![0.0f64; k];
    let max_sweeps = 200_000;
    let mut change = f64::INFINITY;
    for sweep in 0..max_sweeps {
        let mut delta: f64 = 0.0;
        let mut scale: f64 = 0.0;
        for (i, &v) in comp.iter().enumerate() {
            let mut s = rhs[i];
            let mut selfw = 0.0;
            let out = &succ[v as usize * pairs..(v as usize + 1) * pairs];
            for (&w, &p) in out.iter().zip(weights) {
                let j = pos[w as usize];
                if j == usize::MAX {
                    continue;
                }
                if j == i {
                    selfw += p;
                } else {
                    s += p * x[j];
                }
            }
            let new = s / (1.0 - selfw);
            delta = delta.max((new - x[i]).abs());
            scale = scale.max(new.abs());
            x[i] = new;
        }
        change = delta / scale.max(1.0);
        if change < 1e-13 {
            return Ok(x);
        }
        if sweep + 1 == max_sweeps {
            break;
        }
    }
    Err(VerifyError::Solver {
        size: k,
        change,
        sweeps: max_sweeps,
    })
}

/// Strongly connected components of the subgraph on `include`, in reverse topological order
/// (a component comes after every component it can reach). Iterative Tarjan.
fn tarjan(count: usize, pairs: usize, succ: &[u32], include: &[bool]) -> Vec<Vec<u32>> {
    const UNSEEN: u32 = u32::MAX;
    let mut index = vec![UNSEEN; count];
    let mut low = vec![0u32; count];
    let mut on_stack = vec![false; count];
    let mut stack: Vec<u32> = Vec::new();
    let mut calls: Vec<(u32, usize)> = Vec::new();
    let mut counter = 0u32;
    let mut out = Vec::new();
    for root in 0..count {
        if !include[root] || index[root] != UNSEEN {
            continue;
        }
        index[root] = counter;
        low[root] = counter;
        counter += 1;
        stack.push(root as u32);
        on_stack[root] = true;
        calls.push((root as u32, 0));
        while let Some(&mut (v, ref mut edge)) = calls.last_mut() {
            let vu = v as usize;
            if *edge < pairs {
                let w = succ[vu * pairs + *edge] as usize;
                *edge += 1;
                if !include[w] {
                    continue;
                }
                if index[w] == UNSEEN {
                    index[w] = counter;
                    low[w] = counter;
                    counter += 1;
                    stack.push(w as u32);
                    on_stack[w] = true;
                    calls.push((w as u32, 0));
                } else if on_stack[w] {
                    low[vu] = low[vu].min(index[w]);
                }
            } else {
                calls.pop();
                if let Some(&(u, _)) = calls.last() {
                    low[u as usize] = low[u as usize].min(low[vu]);
                }
                if low[vu] == index[vu] {
                    let mut comp = Vec::new();
                    while let Some(w) = stack.pop() {
                        on_stack[w as usize] = false;
                        comp.push(w);
                        if w == v {
                            break;
                        }
                    }
                    out.push(comp);
                }
            }
        }
    }
    out
}

/// Every z-state of a box: radial errors in `-radial..=radial`, angular residues `0..m`
/// (or only `0` when `angular_zero`), for `n` followers.
pub fn box_states(n: usize, radial: i64, m: u32, angular_zero: bool) -> Vec<ZState> {
    let rvals: Vec<i64> = (-radial..=radial).collect();
    let avals: Vec<u32> = if angular_zero {
        vec![0]
    } else {
        (0..m).collect()
    };
    let mut out = Vec::new();
    let mut r = vec![0usize; n];
    loop {
        let mut a = vec![0usize; n];
        loop {
            out.push(ZState {
                radial: r.iter().map(|&i| rvals[i]).collect(),
                angular: a.iter().map(|&i| avals[i]).collect(),
            });
            if !odometer(&mut a, avals.len()) {
                break;
            }
        }
        if !odometer(&mut r, rvals.len()) {
            break;
        }
    }
    out
}

fn odometer(digits: &mut [usize], base: usize) -> bool {
    for d in digits.iter_mut() {
        *d += 1;
        if *d < base {
            return true;
        }
        *d = 0;
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::quantizer::{AngleUpdate, Omega};
    use crate::schedule::Schedule;
    use crate::theorems::{CheckInput, Verdict, check};

    fn problem<'a>(
        targets: &'a [Cell],
        q: LogPolarQuantizer,
        update: AngleUpdate,
        initial: Vec<ZState>,
    ) -> VerifyProblem<'a> {
        VerifyProblem {
            system: ZSystem::new(Omega::new(0.6).expect("valid"), update, q.sectors()),
            quantizer: q,
            d_min: 2.0,
            d_max: 20.0,
            targets,
            initial,
            max_states: DEFAULT_MAX_STATES,
            schedule: Default::default(),
            motion: None,
        }
    }

    #[test]
    fn the_issue_chord_is_an_unsafe_motion_for_straight_paths_and_safe_for_log_polar()
    -> Result<(), Box<dyn std::error::Error>> {
        // Targets (7, 0) x3 at a = 1.25, M = 16, z_r = (-3, -2, 5), z_θ = (13, 3, 0): every
        // reachable cell is safe, but a straight chord passes 1.906 m from its predecessor.
        let q = LogPolarQuantizer::new(1.25, 16)?;
        let t = [Cell::new(7, 0); 3];
        let s = ZState {
            radial: vec![-3, -2, 5],
            angular: vec![13, 3, 0],
        };
        let mut p = problem(&t, q, AngleUpdate::ShortestArc, vec![s.clone()]);
        let cells_only = verify(&p)?;
        assert!(cells_only.safe && cells_only.motion.is_none());
        for (path, safe) in [(PathKind::Straight, false), (PathKind::LogPolar, true)] {
            p.motion = Some(VerifyMotion {
                path,
                offsets: &[],
                stop_at_first_unsafe: false,
            });
            let r = verify(&p)?;
            let m = r.motion.as_ref().ok_or("motion findings")?;
            assert_eq!(r.safe, safe, "{path:?}: {m:?}");
            assert_eq!(m.unsafe_states > 0, !safe);
            if !safe {
                assert!(m.closest_consecutive_m < 1.907, "{m:?}");
            } else {
                assert!(m.closest_consecutive_m > 2.0, "{m:?}");
            }
        }
        Ok(())
    }

    #[test]
    fn two_followers_one_step_apart_need_exactly_one_step() -> Result<(), Box<dyn std::error::Error>>
    {
        let q = LogPolarQuantizer::new(1.25, 8)?;
        let t = [Cell::new(7, 0); 2];
        let s = ZState {
            radial: vec![2, -2],
            angular: vec![0, 0],
        };
        let r = verify(&problem(&t, q, AngleUpdate::ShortestArc, vec![s]))?;
        assert!(r.converges && r.safe);
        assert_eq!(r.expected_steps, Some(1.0));
        Ok(())
    }

    #[test]
    fn three_followers_expected_steps_match_a_hand_computation()
    -> Result<(), Box<dyn std::error::Error>> {
        // z = (1, -1, 0): pair 0 -> (0, 0, 0) done; pair 1 -> (1, 0, -1).
        // From (1, 0, -1): pair 0 -> (0, 1, -1), pair 1 -> (1, -1, 0); both distance-1 swaps.
        // By symmetry every non-target state with one +1 and one -1 has E = 2 if adjacent
        // (+1 next to -1: one pair of two finishes) ... computed: E(adjacent) = 2, E(apart) = 3.
        let q = LogPolarQuantizer::new(1.25, 8)?;
        let t = [Cell::new(7, 0); 3];
        let adjacent = ZState {
            radial: vec![1, -1, 0],
            angular: vec![0, 0, 0],
        };
        let apart = ZState {
            radial: vec![1, 0, -1],
            angular: vec![0, 0, 0],
        };
        let r = verify(&problem(
            &t,
            q,
            AngleUpdate::ShortestArc,
            vec![adjacent, apart],
        ))?;
        let e: Vec<f64> = r
            .per_initial
            .iter()
            .map(|v| v.expected_steps.unwrap_or(f64::NAN))
            .collect();
        // E_adj = 1 + ½·0 + ½·E_apart; E_apart = 1 + ½ E_adj' + ½ E_adj'' (both adjacent)
        // => E_apart = 1 + E_adj, E_adj = 1 + ½(1 + E_adj) => E_adj = 3, E_apart = 4.
        assert!((e[0] - 3.0).abs() < 1e-9, "{e:?}");
        assert!((e[1] - 4.0).abs() < 1e-9, "{e:?}");
        Ok(())
    }

    #[test]
    fn the_swarm_takes_longer_than_either_coordinate_alone()
    -> Result<(), Box<dyn std::error::Error>> {
        // Radial (1, -1, 0) alone and angular (0, 1, 7) ≡ (0, 1, -1) alone both need E = 3
        // steps (the hand computation above); together the swarm needs E[max(T_r, T_θ)], which
        // is more than max(E[T_r], E[T_θ]) = 3: why Theorem 3 needs the sum of the two bounds.
        let q = LogPolarQuantizer::new(1.25, 8)?;
        let t = [Cell::new(7, 0); 3];
        let state = |radial: Vec<i64>, angular: Vec<u32>| ZState { radial, angular };
        let r = verify(&problem(
            &t,
            q,
            AngleUpdate::ShortestArc,
            vec![
                state(vec![1, -1, 0], vec![0, 0, 0]),
                state(vec![0, 0, 0], vec![0, 1, 7]),
                state(vec![1, -1, 0], vec![0, 1, 7]),
            ],
        ))?;
        let e: Vec<f64> = r
            .per_initial
            .iter()
            .map(|v| v.expected_steps.unwrap_or(f64::NAN))
            .collect();
        assert!(
            (e[0] - 3.0).abs() < 1e-9 && (e[1] - 3.0).abs() < 1e-9,
            "{e:?}"
        );
        assert!(e[2] > e[0].max(e[1]) + 0.5, "{e:?}");
        assert!(e[2] <= e[0] + e[1] + 1e-9, "{e:?}");
        eprintln!(
            "E[T_r] = {}, E[T_θ] = {}, E[max(T_r, T_θ)] = {}",
            e[0], e[1], e[2]
        );
        Ok(())
    }

    #[test]
    fn the_angular_counterexample_does_not_converge_under_paper()
    -> Result<(), Box<dyn std::error::Error>> {
        let q = LogPolarQuantizer::new(1.25, 8)?;
        let t = [Cell::new(7, 0); 2];
        let s = ZState {
            radial: vec![0, 0],
            angular: vec![1, 7],
        };
        let r = verify(&problem(&t, q, AngleUpdate::Paper, vec![s.clone()]))?;
        assert!(!r.converges);
        assert!(!r.target_reachable);
        assert_eq!(r.expected_steps, None);
        let r = verify(&problem(&t, q, AngleUpdate::ShortestArc, vec![s]))?;
        assert!(r.converges);
        Ok(())
    }

    #[test]
    fn an_oversized_state_space_is_refused_with_a_clear_message()
    -> Result<(), Box<dyn std::error::Error>> {
        let q = LogPolarQuantizer::new(1.25, 8)?;
        let t = [Cell::new(7, 0); 4];
        let mut p = problem(&t, q, AngleUpdate::ShortestArc, box_states(4, 3, 8, false));
        p.max_states = 1000;
        let e = verify(&p).expect_err("too many states");
        assert!(matches!(e, VerifyError::TooManyStates { limit: 1000, .. }));
        assert!(e.to_string().contains("limit of 1000 states"));
        Ok(())
    }

    /// What [`no_guaranteed_state_fails`] found in one box.
    struct BoxFindings {
        guaranteed: usize,
        /// Guaranteed states with a non-zero radial and a non-zero angular offset.
        both_active: usize,
        /// Guaranteed states whose exact `E[T]` exceeds the paper's `B(max(Δ_r, Δ_θ))`.
        above_paper_bound: usize,
        /// Largest `E[T] / (B(Δ_r) + B(Δ_θ))` over the guaranteed states.
        worst_ratio: f64,
    }

    /// Runs the verifier over every state of a box and checks that every state the theorem
    /// checks call `guaranteed` converges almost surely, stays safe, and needs in expectation
    /// at most the proven Theorem 3 bound `B(Δ_r) + B(Δ_θ)` gossip steps to reach the target in
    /// both coordinates (the verifier's absorbing state is `z = 0` in both).
    fn no_guaranteed_state_fails(
        n: usize,
        m: u32,
        radial: i64,
        update: AngleUpdate,
        k_target: i32,
        d_min: f64,
        d_max: f64,
    ) -> Result<BoxFindings, Box<dyn std::error::Error>> {
        let q = LogPolarQuantizer::new(1.25, m)?;
        let targets: Vec<Cell> = (0..n)
            .map(|i| Cell::new(k_target + i as i32 % 2, (i as u32 * 3) % m))
            .collect();
        let states = box_states(n, radial, m, false);
        let mut p = problem(&targets, q, update, states);
        p.d_min = d_min;
        p.d_max = d_max;
        let report = verify(&p)?;
        let mut found = BoxFindings {
            guaranteed: 0,
            both_active: 0,
            above_paper_bound: 0,
            worst_ratio: 0.0,
        };
        for v in &report.per_initial {
            let cells = v.state.to_cells(&q, &targets);
            let c = check(&CheckInput {
                quantizer: q,
                omega: p.system.omega,
                update,
                d_min,
                d_max,
                targets: &targets,
                initial: &cells,
                snap_displacements_m: &[],
                flight: None,
            });
            if c.verdict == Verdict::Guaranteed {
                found.guaranteed += 1;
                assert!(
                    v.converges,
                    "guaranteed but does not converge: {:?}",
                    v.state
                );
                assert!(v.safe, "guaranteed but unsafe: {:?}", v.state);
                let e = v.expected_steps.ok_or("guaranteed, finite E[T] expected")?;
                let t3 = &c.theorem3;
                assert!(
                    e <= t3.proven_bound_steps + 1e-9,
                    "state {:?}: exact E[T] {e} above the proven Theorem 3 bound B(Δ_r) + B(Δ_θ) = {} + {} = {}",
                    v.state,
                    t3.radial_bound_steps,
                    t3.angular_bound_steps,
                    t3.proven_bound_steps
                );
                found.both_active += usize::from(
                    v.state.radial.iter().any(|&r| r != 0)
                        && v.state.angular.iter().any(|&a| a != 0),
                );
                found.above_paper_bound += usize::from(e > t3.bound_steps + 1e-9);
                found.worst_ratio = found.worst_ratio.max(e / t3.proven_bound_steps);
            }
        }
        // Some states must be unsafe or stuck, else the box tests nothing.
        assert!(report.unsafe_states > 0 || report.stuck_states > 0);
        Ok(found)
    }

    #[test]
    fn no_guaranteed_state_of_small_boxes_fails_to_converge_to_stay_safe_or_to_meet_theorem3()
    -> Result<(), Box<dyn std::error::Error>> {
        // I(2) = 3, I(20) = 13 for a = 1.25; targets at k = 5, 6 put the box edges outside S_0.
        for (n, m, update) in [
            (2, 8, AngleUpdate::ShortestArc),
            (2, 8, AngleUpdate::Paper),
            (3, 8, AngleUpdate::ShortestArc),
            (3, 6, AngleUpdate::Paper),
            (4, 4, AngleUpdate::ShortestArc),
            (4, 3, AngleUpdate::Paper),
        ] {
            let f = no_guaranteed_state_fails(n, m, 3, update, 5, 2.0, 20.0)?;
            assert!(
                f.guaranteed > 0,
                "no guaranteed state in the box n={n} m={m} {update}"
            );
            // Under shortest-arc with M > 4 (a lift window of 2 fits below M/2) the box holds
            // guaranteed states moving in both coordinates.
            if update == AngleUpdate::ShortestArc && m > 4 {
                assert!(
                    f.both_active > 0,
                    "n={n} m={m}: no state with both coordinates active"
                );
            }
            // The paper's single-span bound is not proven for the swarm, but on these boxes it is
            // never exceeded either (the boxes are far from the worst case): recorded, not assumed.
            assert_eq!(f.above_paper_bound, 0, "n={n} m={m} {update}");
            eprintln!(
                "n={n} M={m} {update}: {} guaranteed ({} both coordinates active), E[T] at most {:.4} of B(Δ_r) + B(Δ_θ), {} above the paper's B(max)",
                f.guaranteed, f.both_active, f.worst_ratio, f.above_paper_bound
            );
        }
        Ok(())
    }

    #[test]
    fn parallel_equals_sequential_below_five_followers_and_draws_two_pairs_at_five()
    -> Result<(), Box<dyn std::error::Error>> {
        let q = LogPolarQuantizer::new(1.25, 8)?;
        // Four followers: three pairs, no two of them three apart: one pair per round.
        let t = [Cell::new(7, 0); 4];
        let s = ZState {
            radial: vec![3, -1, -2, 0],
            angular: vec![1, 0, 7, 0],
        };
        let mut p = problem(&t, q, AngleUpdate::ShortestArc, vec![s.clone()]);
        let seq = verify(&p)?;
        p.schedule = Schedule::Parallel;
        let par = verify(&p)?;
        assert_eq!(par.states, seq.states);
        let (es, ep) = (
            seq.expected_steps.ok_or("finite")?,
            par.expected_steps.ok_or("finite")?,
        );
        assert!((es - ep).abs() < 1e-9, "{es} vs {ep}");
        assert_eq!(par.expected_rounds, par.expected_steps);
        assert_eq!(seq.expected_rounds, None);
        // Five followers, radial errors (2, -2, 0, 0, 0): the set {0, 3} (probability 1/2)
        // settles pair 0 at once; {1} and {2} (1/4 each) are single steps.
        let t = [Cell::new(7, 0); 5];
        let s = ZState {
            radial: vec![2, -2, 0, 0, 0],
            angular: vec![0; 5],
        };
        let mut p = problem(&t, q, AngleUpdate::ShortestArc, vec![s]);
        p.schedule = Schedule::Parallel;
        let par = verify(&p)?;
        assert_eq!(par.transitions, par.states * 3, "three sets per state");
        assert!(par.converges && par.safe);
        Ok(())
    }

    #[test]
    fn the_parallel_verifier_agrees_with_the_parallel_simulator()
    -> Result<(), Box<dyn std::error::Error>> {
        let q = LogPolarQuantizer::new(1.25, 8)?;
        let t = [Cell::new(7, 0); 6];
        let s = ZState {
            radial: vec![2, -1, -2, 0, 2, -1],
            angular: vec![1, 0, 0, 7, 0, 0],
        };
        let mut p = problem(&t, q, AngleUpdate::ShortestArc, vec![s.clone()]);
        p.schedule = Schedule::Parallel;
        let exact = verify(&p)?;
        let (steps, rounds) = (
            exact.expected_steps.ok_or("finite steps")?,
            exact.expected_rounds.ok_or("finite rounds")?,
        );
        assert!(
            rounds < steps,
            "a parallel round updates more than one pair on average"
        );
        let k = 20_000;
        let sim = crate::simulate::Simulator::new(p.system, &s, 10_000_000)?
            .with_schedule(Schedule::Parallel)
            .simulate(k, 99);
        assert_eq!(sim.target, k);
        let rs: Vec<f64> = sim
            .trials
            .iter()
            .map(|t| t.rounds.unwrap_or(0) as f64)
            .collect();
        let mean_r = rs.iter().sum::<f64>() / k as f64;
        let sd_r = (rs.iter().map(|r| (r - mean_r).powi(2)).sum::<f64>() / (k as f64 - 1.0)).sqrt();
        // 5 standard errors: a false failure has probability below 1e-6.
        let tol_s = 5.0 * sim.std_steps / (k as f64).sqrt();
        let tol_r = 5.0 * sd_r / (k as f64).sqrt();
        assert!(
            (sim.mean_steps - steps).abs() <= tol_s,
            "steps {} vs exact {steps} ± {tol_s}",
            sim.mean_steps
        );
        assert!(
            (mean_r - rounds).abs() <= tol_r,
            "rounds {mean_r} vs exact {rounds} ± {tol_r}"
        );
        Ok(())
    }

    #[test]
    fn on_small_boxes_parallel_converges_and_stays_safe_wherever_sequential_does()
    -> Result<(), Box<dyn std::error::Error>> {
        let q = LogPolarQuantizer::new(1.25, 8)?;
        for n in [5usize, 6] {
            let t: Vec<Cell> = (0..n).map(|i| Cell::new(6 + i as i32 % 2, 0)).collect();
            let states = box_states(n, 2, 8, true);
            let mut p = problem(&t, q, AngleUpdate::ShortestArc, states);
            p.d_min = 2.0;
            p.d_max = 7.0;
            let seq = verify(&p)?;
            p.schedule = Schedule::Parallel;
            let par = verify(&p)?;
            assert!(
                seq.unsafe_states > 0 && seq.stuck_states > 0,
                "the box tests nothing"
            );
            let mut both = 0;
            for (a, b) in seq.per_initial.iter().zip(&par.per_initial) {
                assert_eq!(a.converges, b.converges, "n={n} {:?}", a.state);
                // Every parallel round is a sequence of sequential steps: what parallel reaches,
                // sequential reaches too.
                assert!(
                    b.safe || !a.safe,
                    "n={n} {:?}: unsafe only under parallel",
                    a.state
                );
                both += usize::from(a.converges && a.safe);
            }
            assert!(par.states <= seq.states);
            assert!(both > 0);
        }
        Ok(())
    }
}
