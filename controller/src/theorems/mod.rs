//! The paper's theorems as checks on a concrete scenario, gathered in one [`CheckReport`]
//! that ends in a single [`Verdict`].
//!
//! `guaranteed` means: the z-system converges to the target with probability 1 and every cell
//! it visits lies in the safe set. It requires the radial sum condition (Theorem 1), the sound
//! angular condition (docs/model.md §2; Theorem 1's angular condition is reported but flagged
//! as insufficient), a safe target and `S_0` membership (Theorem 2).

use crate::flown::{FlightSpec, FlownReport, Lattice, check_flight};
use crate::quantizer::{AngleUpdate, Cell, LogPolarQuantizer, Omega};
use crate::zsystem::{ZState, lift_angular};
use serde::Serialize;

mod checks;

/// What the checks look at.
#[derive(Debug, Clone)]
pub struct CheckInput<'a> {
    /// The scenario's quantizer: `a` and `M` fix the lattice the targets must lie on.
    pub quantizer: LogPolarQuantizer,
    /// `ω`.
    pub omega: Omega,
    /// How the angular mean normalises the difference; with `paper` the sound angular check
    /// holds only for all-zero angular errors.
    pub update: AngleUpdate,
    /// Minimum safe distance, metres.
    pub d_min: f64,
    /// Maximum safe distance, metres.
    pub d_max: f64,
    /// Target cells, one per follower.
    pub targets: &'a [Cell],
    /// Initial cells, one per follower.
    pub initial: &'a [Cell],
    /// For each target given off the lattice, the distance it was moved when snapped (metres);
    /// empty when the targets were given as cells.
    pub snap_displacements_m: &'a [f64],
    /// The motion the runtime flies: with it, `guaranteed` also needs the flown paths, every
    /// pair of drones and the schedule's capture skew to be safe ([`crate::flown`]); `None`
    /// decides the paper's statement about cells only.
    pub flight: Option<FlightSpec<'a>>,
}

/// The single verdict of a [`CheckReport`]: `guaranteed` only if every required check holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Verdict {
    /// Converges to the target and stays safe.
    Guaranteed,
    /// At least one sufficient condition fails (see the reasons).
    NotGuaranteed,
}

impl Verdict {
    /// `guaranteed` or `not-guaranteed`.
    pub fn name(self) -> &'static str {
        match self {
            Verdict::Guaranteed => "guaranteed",
            Verdict::NotGuaranteed => "not-guaranteed",
        }
    }
}

/// One check's result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TheoremResult {
    /// Stable id: `targets_on_lattice`, `target_safe`, `theorem1_radial`,
    /// `theorem1_angular_paper`, `angular_sound`, `theorem2_s0`, `remark1_nonempty`,
    /// `omega_ties`.
    pub id: &'static str,
    /// Human title.
    pub title: &'static str,
    /// Whether the condition holds.
    pub holds: bool,
    /// Whether it is one of the sufficient conditions the verdict requires.
    pub required: bool,
    /// What was computed.
    pub detail: String,
}

/// Theorem 3, the expected number of gossip steps to converge, in two forms.
///
/// Write `B(Δ) = Δ²/8 · N(N²-1)(N-1)/4` (Kashyap, Başar and Srikant's bound for quantized
/// averaging on a chain whose values span at most `Δ`). The paper bounds each coordinate's
/// convergence time by `B` of that coordinate's span and states `E[T] <= B(max(Δ_r, Δ_θ))`
/// ([`Theorem3::bound_steps`]). That is not proven for the swarm: the swarm has converged only
/// when both coordinates have, `T = max(T_r, T_θ)`, and `E[max(T_r, T_θ)]` can exceed
/// `max(E[T_r], E[T_θ])`. What is proven is
/// `E[T] = E[max(T_r, T_θ)] <= E[T_r + T_θ] = E[T_r] + E[T_θ] <= B(Δ_r) + B(Δ_θ)`
/// ([`Theorem3::proven_bound_steps`]). The per-coordinate bounds hold under the shared schedule:
/// both coordinates move in the same gossip steps, but each coordinate's offsets evolve by
/// eq. 5 from their own values and the drawn pair alone, and the pairs are drawn independently
/// of the state, so each coordinate by itself is the quantized averaging chain the per-coordinate
/// bound is about (docs/model.md §1, Theorem 3).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Theorem3 {
    /// `Δ = max(I(d_max) - I(d_min), M - 1)`, the paper's single span.
    pub delta: i64,
    /// `Δ_r = I(d_max) - I(d_min)`.
    pub radial_span: i64,
    /// `Δ_θ = M - 1`.
    pub angular_span: i64,
    /// Number of followers `N`.
    pub followers: usize,
    /// The paper's statement `B(Δ) = Δ²/8 · N(N²-1)(N-1)/4` with `Δ = max(Δ_r, Δ_θ)`: it bounds
    /// each coordinate's expected convergence time, NOT proven for the swarm (both coordinates).
    pub bound_steps: f64,
    /// `B(Δ_r)`: the bound on `E[T_r]`, the radial offsets' expected convergence time.
    pub radial_bound_steps: f64,
    /// `B(Δ_θ)`: the bound on `E[T_θ]`, the angular offsets' expected convergence time.
    pub angular_bound_steps: f64,
    /// `B(Δ_r) + B(Δ_θ)`: the proven bound on the swarm's expected number of gossip steps
    /// `E[max(T_r, T_θ)]`.
    pub proven_bound_steps: f64,
    /// Whether the bounds apply (the verdict is `guaranteed`).
    pub applies: bool,
    /// `N = 2`: the bounds are the exact worst case of the one pair's deterministic steps, not
    /// `B(Δ)` (the transcribed Lemma 7 gives `B(2) = 0.75` steps for `z = (1, -1)`, which takes
    /// exactly 1).
    pub exact_two_followers: bool,
}

/// Steps of the two-follower chain (one pair, drawn every step) from offsets `(d/2, -d/2)`:
/// the difference `d` becomes `d - 2 round(ω d)` each step; `None` if it never reaches 0.
pub fn two_follower_steps(omega: Omega, d: i64) -> Option<u64> {
    let mut d = d;
    for steps in 0..=64 {
        if d == 0 {
            return Some(steps);
        }
        d -= 2 * omega.round_times(d);
    }
    None
}

impl Theorem3 {
    /// Theorem 3 for two followers: the one pair is drawn every step, so the chain is
    /// deterministic; each coordinate's bound is the most steps any difference within its span
    /// takes ([`two_follower_steps`]), and the swarm's `T = max(T_r, T_θ)` is at most the larger.
    pub fn two_followers(radial_span: i64, angular_span: i64, omega: Omega) -> Self {
        let worst = |span: i64| -> f64 {
            (0..=span.clamp(0, 1 << 20))
                .step_by(2)
                .map(|d| two_follower_steps(omega, d).map_or(f64::INFINITY, |s| s as f64))
                .fold(0.0, f64::max)
        };
        let (r, a) = (worst(radial_span), worst(angular_span));
        Self {
            delta: radial_span.max(angular_span),
            radial_span,
            angular_span,
            followers: 2,
            bound_steps: r.max(a),
            radial_bound_steps: r,
            angular_bound_steps: a,
            proven_bound_steps: r.max(a),
            applies: false,
            exact_two_followers: true,
        }
    }

    /// Theorem 3 for spans `Δ_r`, `Δ_θ` and `n` followers (`applies` false).
    pub fn new(radial_span: i64, angular_span: i64, n: usize) -> Self {
        let delta = radial_span.max(angular_span);
        let radial_bound_steps = theorem3_bound(radial_span, n);
        let angular_bound_steps = theorem3_bound(angular_span, n);
        Self {
            delta,
            radial_span,
            angular_span,
            followers: n,
            bound_steps: theorem3_bound(delta, n),
            radial_bound_steps,
            angular_bound_steps,
            proven_bound_steps: radial_bound_steps + angular_bound_steps,
            applies: false,
            exact_two_followers: false,
        }
    }
}

/// All checks and the verdict.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CheckReport {
    /// `guaranteed` or `not-guaranteed`.
    pub verdict: Verdict,
    /// Every reason for `not-guaranteed` (empty when guaranteed).
    pub reasons: Vec<String>,
    /// Every check, in order.
    pub theorems: Vec<TheoremResult>,
    /// Theorem 3.
    pub theorem3: Theorem3,
    /// `I(d_min)`.
    pub i_d_min: i64,
    /// `I(d_max)`.
    pub i_d_max: i64,
    /// The open interval `(lo, hi)` every radial error must lie in for `S_0` (Theorem 2).
    pub s0_interval: (i64, i64),
    /// Initial radial index errors (not serialized: a report is written beside the scenario it
    /// checks, whose initial state gives them).
    #[serde(skip_serializing)]
    pub z_radial: Vec<i64>,
    /// Initial angular index errors (mod M; not serialized, like `z_radial`).
    #[serde(skip_serializing)]
    pub z_angular: Vec<u32>,
    /// The lift of the angular errors used by the sound condition, if it exists.
    pub z_angular_lifted: Option<Vec<i64>>,
    /// The checks of the flown motion (absent when the input had no [`FlightSpec`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub flight: Option<FlownReport>,
}

impl CheckReport {
    /// The check with this [`TheoremResult::id`], `None` for an unknown id.
    pub fn get(&self, id: &str) -> Option<&TheoremResult> {
        self.theorems.iter().find(|t| t.id == id)
    }
}

/// `B(Δ) = Δ²/8 · N(N²-1)(N-1)/4` for `n` followers and span `delta` (see [`Theorem3`]).
pub fn theorem3_bound(delta: i64, n: usize) -> f64 {
    let d = delta as f64;
    let n = n as f64;
    d * d / 8.0 * (n * (n * n - 1.0) * (n - 1.0)) / 4.0
}

/// Runs every check.
///
/// Input lengths must agree (`targets.len() == initial.len() >= 2`), radii must be
/// quantizable; otherwise the report is `not-guaranteed` with that reason.
pub fn check(input: &CheckInput<'_>) -> CheckReport {
    let q = input.quantizer;
    let m = q.sectors();
    let n = input.targets.len();
    let mut theorems = Vec::new();
    let mut reasons = Vec::new();

    let i_d_min = q
        .radial_index(input.d_min)
        .map(i64::from)
        .unwrap_or(i64::MIN / 4);
    let i_d_max = q
        .radial_index(input.d_max)
        .map(i64::from)
        .unwrap_or(i64::MAX / 4);
    let radial_span = i_d_max - i_d_min;
    let angular_span = i64::from(m) - 1;
    let mut theorem3 = if n == 2 {
        Theorem3::two_followers(radial_span, angular_span, input.omega)
    } else {
        Theorem3::new(radial_span, angular_span, n)
    };

    if n != input.initial.len() || n < 2 {
        reasons.push(format!(
            "{} targets and {} initial cells: expected the same number, at least 2",
            n,
            input.initial.len()
        ));
        return CheckReport {
            verdict: Verdict::NotGuaranteed,
            reasons,
            theorems,
            theorem3,
            i_d_min,
            i_d_max,
            s0_interval: (0, 0),
            z_radial: Vec::new(),
            z_angular: Vec::new(),
            z_angular_lifted: None,
            flight: None,
        };
    }
    let z = ZState::from_cells(&q, input.initial, input.targets);

    checks::targets_on_lattice(input, n, &mut theorems);
    checks::target_safe(input, &mut theorems, &mut reasons);
    checks::theorem1_radial(&z, n, &mut theorems, &mut reasons);
    let t1a = checks::theorem1_angular_paper(&z, m, &mut theorems);
    // The sound angular condition.
    let lifted = lift_angular(&z.angular, m);
    let all_zero = z.angular.iter().all(|&v| v == 0);
    checks::angular_sound(
        input,
        &z,
        &lifted,
        all_zero,
        t1a,
        &mut theorems,
        &mut reasons,
    );
    let (lo, hi) = checks::theorem2(input, &z, (i_d_min, i_d_max), &mut theorems, &mut reasons);
    checks::omega_ties(input, radial_span, &mut theorems);
    let flight = input.flight.as_ref().and_then(|spec| {
        flown_motion(
            input,
            spec,
            &z,
            (&lifted, all_zero),
            &mut theorems,
            &mut reasons,
        )
    });

    let verdict = if reasons.is_empty() {
        Verdict::Guaranteed
    } else {
        Verdict::NotGuaranteed
    };
    theorem3.applies = verdict == Verdict::Guaranteed;
    CheckReport {
        verdict,
        reasons,
        theorems,
        theorem3,
        i_d_min,
        i_d_max,
        s0_interval: (lo, hi),
        z_radial: z.radial,
        z_angular: z.angular,
        z_angular_lifted: lifted,
        flight,
    }
}

/// The flown motion, on the reachable box of the windows (docs/model.md §7): its checks are
/// appended (required), or one undecided check when the angular offsets have no window.
fn flown_motion(
    input: &CheckInput<'_>,
    spec: &FlightSpec<'_>,
    z: &ZState,
    (lifted, all_zero): (&Option<Vec<i64>>, bool),
    theorems: &mut Vec<TheoremResult>,
    reasons: &mut Vec<String>,
) -> Option<FlownReport> {
    let q = input.quantizer;
    let mut flight = None;
    let angular = match (input.update, lifted) {
        (AngleUpdate::ShortestArc, Some(l)) => Some((
            l.iter().copied().min().unwrap_or(0),
            l.iter().copied().max().unwrap_or(0),
        )),
        (AngleUpdate::Paper, _) if all_zero => Some((0, 0)),
        _ => None,
    };
    match angular {
            Some(angular) => {
                let radial = (
                    z.radial.iter().copied().min().unwrap_or(0),
                    z.radial.iter().copied().max().unwrap_or(0),
                );
                let f = check_flight(
                    &Lattice {
                        quantizer: q,
                        omega: input.omega,
                        d_min: input.d_min,
                        d_max: input.d_max,
                        targets: input.targets,
                        radial,
                        angular,
                    },
                    spec,
                );
                let f = exact_motion(input, spec, z, f);
                for c in &f.checks {
                    theorems.push(TheoremResult {
                        id: c.id,
                        title: c.title,
                        holds: c.holds,
                        required: true,
                        detail: c.detail.clone(),
                    });
                    if let Some(r) = &c.reason {
                        reasons.push(r.clone());
                    }
                }
                flight = Some(f);
            }
            None => theorems.push(TheoremResult {
                id: "motion_consecutive",
                title: "the flown motion keeps the drones in the safe set",
                holds: false,
                required: false,
                detail: "not decided: without the sound angular condition the angular offsets have no window".to_string(),
            }),
        }
    flight
}

/// Reachable states up to which `check` replaces a failed box bound by the exact exploration.
pub const EXACT_MOTION_STATES: usize = 20_000;

/// Followers up to which `check` explores exactly (under `async` every set of disjoint pairs
/// is flown at independent phases, and their number grows quickly with `N`).
pub const EXACT_MOTION_FOLLOWERS: usize = 8;

/// When the box bound of [`crate::flown`] fails for the chords or for two non-consecutive
/// drones, the reachable states of the actual initial state are explored (as `swarm verify`
/// does) and every motion that can start in one of them is flown exactly: for `straight`
/// paths the distance over one motion has a closed form, and motions of disjoint pairs at
/// independent phases (`async`) an exact zonotope distance, so the result replaces the bound.
/// `log-polar` paths keep the bound (their distances between non-consecutive drones are
/// sampled, not exact), and so do state spaces above [`EXACT_MOTION_STATES`].
fn exact_motion(
    input: &CheckInput<'_>,
    spec: &FlightSpec<'_>,
    z: &ZState,
    mut f: FlownReport,
) -> FlownReport {
    use crate::verify::{VerifyMotion, VerifyProblem, verify};
    use crate::zsystem::ZSystem;
    let failed = |id: &str| f.checks.iter().any(|c| c.id == id && !c.holds);
    if spec.path != crate::motion::PathKind::Straight
        || !(failed("motion_consecutive") || failed("motion_any_pair"))
    {
        return f;
    }
    if input.targets.len() > EXACT_MOTION_FOLLOWERS {
        for c in f.checks.iter_mut() {
            if !c.holds && (c.id == "motion_consecutive" || c.id == "motion_any_pair") {
                c.detail.push_str(&format!(
                    "; the exact exploration is done for up to {EXACT_MOTION_FOLLOWERS} followers, so the bound decides"
                ));
            }
        }
        return f;
    }
    if spec.tracking_error_m > 0.0 {
        // The exact exploration knows no tracking margin: the box bound decides.
        for c in f.checks.iter_mut() {
            if !c.holds && (c.id == "motion_consecutive" || c.id == "motion_any_pair") {
                c.detail.push_str(
                    "; with vehicle.tracking_error_m the exact exploration is not made, so the bound decides",
                );
            }
        }
        return f;
    }
    let q = input.quantizer;
    // (Without a tracking margin these are the bounds themselves.)
    let (d_lo, d_hi) = (input.d_min, input.d_max);
    let problem = VerifyProblem {
        system: ZSystem::new(input.omega, input.update, q.sectors()),
        quantizer: q,
        d_min: d_lo,
        d_max: d_hi,
        targets: input.targets,
        initial: vec![z.clone()],
        max_states: EXACT_MOTION_STATES,
        schedule: spec.schedule,
        motion: Some(VerifyMotion {
            path: spec.path,
            offsets: spec.offsets,
            stop_at_first_unsafe: true,
        }),
    };
    let Ok(r) = verify(&problem) else {
        for c in f.checks.iter_mut() {
            if !c.holds && (c.id == "motion_consecutive" || c.id == "motion_any_pair") {
                c.detail.push_str(&format!(
                    "; the exact exploration of the reachable states exceeds {EXACT_MOTION_STATES} states, so the bound decides"
                ));
            }
        }
        return f;
    };
    let Some(m) = r.motion else { return f };
    let example = m
        .example
        .as_ref()
        .map(|s| format!(" (e.g. from z_r = {:?}, z_θ = {:?})", s.radial, s.angular))
        .unwrap_or_default();
    // The flight stops at the first unsafe motion: a check whose own condition was not
    // violated by then is not decided by it and keeps the bound's verdict.
    let stopped = m.unsafe_states > 0;
    let undecided = " (the exact exploration stopped at the first unsafe motion, of another kind, so the bound decides this one)";
    for c in f.checks.iter_mut() {
        match c.id {
            "motion_consecutive" if !c.holds => {
                let bad = m.closest_consecutive_m <= d_lo || m.farthest_consecutive_m >= d_hi;
                if bad {
                    c.detail = format!(
                        "exact exploration of the {} reachable states: a motion brings a follower within {:.3} m of its predecessor{example} (farthest {:.3} m)",
                        r.states, m.closest_consecutive_m, m.farthest_consecutive_m
                    );
                    c.reason = Some(format!(
                        "a reachable straight-line motion brings a follower within {:.3} m of its predecessor (d_min = {}){example}: use motion.path = \"log-polar\", whose radius stays between the two cells' radii, or a d_min with more margin",
                        m.closest_consecutive_m, d_lo
                    ));
                } else if stopped {
                    c.detail.push_str(undecided);
                } else {
                    c.holds = true;
                    c.reason = None;
                    c.detail = format!(
                        "exact over the {} reachable states and every motion that can start in them: closest {:.3} m, farthest {:.3} m (the box bound alone allowed {:.3} m)",
                        r.states,
                        m.closest_consecutive_m,
                        m.farthest_consecutive_m,
                        f.min_consecutive_m
                    );
                }
            }
            "motion_any_pair" if !c.holds => {
                let (a, b) = m.closest_nonconsecutive_pair;
                if m.closest_nonconsecutive_m <= d_lo {
                    c.detail = format!(
                        "exact exploration of the {} reachable states: drones {a} and {b} come within {:.3} m{example}",
                        r.states, m.closest_nonconsecutive_m
                    );
                    c.reason = Some(format!(
                        "drones {a} and {b} (not consecutive) come within {:.3} m of each other in a reachable motion{example}: the paper's safety covers consecutive drones only; choose a formation whose non-consecutive drones stay farther apart (a larger spacing_m), smaller initial errors, or a larger d_min margin",
                        m.closest_nonconsecutive_m
                    ));
                } else if stopped {
                    c.detail.push_str(undecided);
                } else {
                    c.holds = true;
                    c.reason = None;
                    c.detail = format!(
                        "exact over the {} reachable states and every motion that can start in them: closest non-consecutive drones {:.3} m (drones {a} and {b}; the box bound alone allowed {:.3} m)",
                        r.states,
                        m.closest_nonconsecutive_m,
                        f.min_any_lower_bound_m.unwrap_or(0.0).max(0.0)
                    );
                }
            }
            _ => {}
        }
    }
    f.exact_states = Some(r.states);
    f
}

#[cfg(test)]
mod tests;
