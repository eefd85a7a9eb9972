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
use solve::expected_steps;
use std::collections::HashMap;

mod solve;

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

/// One choice of a round: the pairs it updates, its probability and its cost in steps.
type Choice = (Vec<usize>, f64, f64);

/// Explores and decides. See the module docs.
pub fn verify(problem: &VerifyProblem<'_>) -> Result<VerifyReport, VerifyError> {
    let (n, m) = check_input(problem)?;
    let codec = codec_for(problem, n, m)?;
    let choices = round_choices(problem, n)?;
    let width = choices.len();
    let weights: Vec<f64> = choices.iter().map(|c| c.1).collect();

    let Explored {
        keys,
        succ,
        initial_ids,
    } = explore(problem, &codec, &choices)?;
    let count = keys.len();
    let target_key = codec.encode(&vec![0; n], &vec![0; n]);
    let target = keys.iter().position(|&k| k == target_key);

    // Safety of each state, then of the motions that start in each state.
    let mut unsafe_flag = unsafe_cells(problem, &codec, &keys);
    let motion = problem.motion.map(|mo| {
        let graph = Graph {
            codec: &codec,
            keys: &keys,
            succ: &succ,
            choices: &choices,
        };
        motion_findings(problem, mo, &graph, &mut unsafe_flag)
    });

    let reverse = Reverse::new(count, width, &succ);
    let mut seed = vec![false; count];
    if let Some(t) = target {
        seed[t] = true;
    }
    let reaches_target = reverse.reach(&seed);
    let stuck: Vec<bool> = reaches_target.iter().map(|r| !r).collect();
    let reaches_stuck = reverse.reach(&stuck);
    let reaches_unsafe = reverse.reach(&unsafe_flag);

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

/// Checks the followers and the initial states; returns the followers `n` and the sectors `M`.
fn check_input(problem: &VerifyProblem<'_>) -> Result<(usize, u32), VerifyError> {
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
    Ok((n, m))
}

/// The key layout of the states reachable from the initial ones, refused when a state does not
/// fit 128 bits.
fn codec_for(problem: &VerifyProblem<'_>, n: usize, m: u32) -> Result<Codec, VerifyError> {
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
    Ok(Codec {
        n,
        rmin,
        rbits,
        abits,
    })
}

/// The choices of one round under the problem's schedule.
fn round_choices(problem: &VerifyProblem<'_>, n: usize) -> Result<Vec<Choice>, VerifyError> {
    let pairs = n - 1;
    Ok(match problem.schedule {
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
    })
}

/// The explored state space.
struct Explored {
    /// Every reachable state's key, by id.
    keys: Vec<u128>,
    /// The successors of state `id` under each choice: `succ[id * width + choice]`.
    succ: Vec<u32>,
    /// The id of each initial state.
    initial_ids: Vec<u32>,
}

/// Explores every state reachable from the initial ones, breadth first, refusing more than
/// [`VerifyProblem::max_states`].
fn explore(
    problem: &VerifyProblem<'_>,
    codec: &Codec,
    choices: &[Choice],
) -> Result<Explored, VerifyError> {
    let n = codec.n;
    let m = problem.system.sectors;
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
        for (set, _, _) in choices {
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
    Ok(Explored {
        keys,
        succ,
        initial_ids,
    })
}

/// Per state, whether a radial cell's quantization region leaves `[d_min, d_max]`.
fn unsafe_cells(problem: &VerifyProblem<'_>, codec: &Codec, keys: &[u128]) -> Vec<bool> {
    let n = codec.n;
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
    let mut radial = vec![0i64; n];
    let mut angular = vec![0u32; n];
    let mut unsafe_flag = vec![false; keys.len()];
    for (id, &key) in keys.iter().enumerate() {
        codec.decode(key, &mut radial, &mut angular);
        unsafe_flag[id] = radial
            .iter()
            .zip(&zrange)
            .any(|(&z, &(lo, hi))| (z as f64) < lo || (z as f64) > hi);
    }
    unsafe_flag
}

/// The explored graph, as the motion checks read it.
struct Graph<'g> {
    codec: &'g Codec,
    keys: &'g [u128],
    succ: &'g [u32],
    choices: &'g [Choice],
}

/// Flies the motions that start in each state (in id order), marks the states whose motion is
/// unsafe in `unsafe_flag` and gathers the distances.
fn motion_findings(
    problem: &VerifyProblem<'_>,
    mo: VerifyMotion<'_>,
    graph: &Graph<'_>,
    unsafe_flag: &mut [bool],
) -> MotionFindings {
    let Graph {
        codec,
        keys,
        succ,
        choices,
    } = *graph;
    let n = codec.n;
    let width = choices.len();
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
    let mut radial = vec![0i64; n];
    let mut angular = vec![0u32; n];
    let (mut r2, mut a2) = (vec![0i64; n], vec![0u32; n]);
    for id in 0..keys.len() {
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
}

/// The reverse edges of the explored graph, in compressed sparse rows.
struct Reverse {
    /// The predecessors of state `v` are `pred[start[v]..start[v + 1]]`.
    start: Vec<u32>,
    pred: Vec<u32>,
}

impl Reverse {
    fn new(count: usize, width: usize, succ: &[u32]) -> Self {
        let mut indeg = vec![0u32; count + 1];
        for &t in succ {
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
        Reverse { start: indeg, pred }
    }

    /// The states that reach a seed (the seeds included).
    fn reach(&self, seeds: &[bool]) -> Vec<bool> {
        let count = seeds.len();
        let mut mark = seeds.to_vec();
        let mut stack: Vec<u32> = (0..count as u32).filter(|&i| mark[i as usize]).collect();
        while let Some(v) = stack.pop() {
            let (a, b) = (
                self.start[v as usize] as usize,
                self.start[v as usize + 1] as usize,
            );
            for &u in &self.pred[a..b] {
                if !mark[u as usize] {
                    mark[u as usize] = true;
                    stack.push(u);
                }
            }
        }
        mark
    }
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
mod tests;
