//! The checks of [`super::check`], one function per theorem or condition, each appending its
//! [`TheoremResult`] (and the reason the guarantee fails, if it does) in the report's order.

use super::{CheckInput, TheoremResult};
use crate::quantizer::AngleUpdate;
use crate::zsystem::ZState;

/// Whether the targets lie on the lattice (information: snapped targets are reported).
pub(super) fn targets_on_lattice(
    input: &CheckInput<'_>,
    n: usize,
    theorems: &mut Vec<TheoremResult>,
) {
    let snapped = input
        .snap_displacements_m
        .iter()
        .filter(|d| **d > 1e-9)
        .count();
    let largest = input
        .snap_displacements_m
        .iter()
        .copied()
        .fold(0.0f64, f64::max);
    theorems.push(TheoremResult {
        id: "targets_on_lattice",
        title: "targets y* lie on the lattice W",
        holds: true,
        required: false,
        detail: if snapped == 0 {
            "every target is a lattice cell".to_string()
        } else {
            format!(
                "{snapped} of {n} targets were snapped to the nearest cell (largest move {largest:.3} m); the controller converges to the snapped targets"
            )
        },
    });
}

/// The target in the safe set (Theorem 2's precondition), per cell value.
pub(super) fn target_safe(
    input: &CheckInput<'_>,
    theorems: &mut Vec<TheoremResult>,
    reasons: &mut Vec<String>,
) {
    let q = input.quantizer;
    let unsafe_targets: Vec<usize> = input
        .targets
        .iter()
        .enumerate()
        .filter(|(_, c)| {
            let r = q.radial_value(c.k);
            !(input.d_min < r && r < input.d_max)
        })
        .map(|(i, _)| i + 1)
        .collect();
    let target_safe = unsafe_targets.is_empty();
    theorems.push(TheoremResult {
        id: "target_safe",
        title: "target y* in the safe set (d_min < r_i* < d_max)",
        holds: target_safe,
        required: true,
        detail: if target_safe {
            format!(
                "every target radius a^k* lies in ({}, {}) m",
                input.d_min, input.d_max
            )
        } else {
            format!("targets of followers {unsafe_targets:?} lie outside the safe set")
        },
    });
    if !target_safe {
        reasons.push(format!(
            "the target is not in the safe set: followers {unsafe_targets:?} have target radii outside ({}, {}) m",
            input.d_min, input.d_max
        ));
    }
}

/// Theorem 1, radial: the radial errors sum to 0.
pub(super) fn theorem1_radial(
    z: &ZState,
    n: usize,
    theorems: &mut Vec<TheoremResult>,
    reasons: &mut Vec<String>,
) {
    let sum_r: i64 = z.radial.iter().sum();
    let t1r = sum_r == 0;
    theorems.push(TheoremResult {
        id: "theorem1_radial",
        title: "Theorem 1 (radial): Σ I(r_i) = Σ I(r_i*)",
        holds: t1r,
        required: true,
        detail: format!("Σ z_r = {sum_r}"),
    });
    if !t1r {
        reasons.push(format!(
            "Theorem 1 radial condition fails: Σ z_r = {sum_r} ≠ 0, so the radial errors settle in ξ = {{L, L+1}} with L = {} instead of 0",
            sum_r.div_euclid(n as i64)
        ));
    }
}

/// Theorem 1, angular, as the paper states it (reported, not required); returns whether it holds.
pub(super) fn theorem1_angular_paper(
    z: &ZState,
    m: u32,
    theorems: &mut Vec<TheoremResult>,
) -> bool {
    let mm = i64::from(m);
    let sum_a: i64 = z.angular.iter().map(|&v| i64::from(v)).sum();
    let t1a = sum_a.rem_euclid(mm) == 0;
    theorems.push(TheoremResult {
        id: "theorem1_angular_paper",
        title: "Theorem 1 (angular, paper): Σ z_θ ≡ 0 (mod M) — NOT sufficient (docs/model.md §2)",
        holds: t1a,
        required: false,
        detail: format!(
            "Σ z_θ = {sum_a} ≡ {} (mod {m}); this condition alone does not imply convergence",
            sum_a.rem_euclid(mm)
        ),
    });

    t1a
}

/// The sound angular condition (docs/model.md §2), given the lift of the angular errors and
/// whether they are all 0; `t1a` is whether Theorem 1's angular condition holds.
pub(super) fn angular_sound(
    input: &CheckInput<'_>,
    z: &ZState,
    lifted: &Option<Vec<i64>>,
    all_zero: bool,
    t1a: bool,
    theorems: &mut Vec<TheoremResult>,
    reasons: &mut Vec<String>,
) {
    let m = input.quantizer.sectors();
    let (sound, detail) = match input.update {
        AngleUpdate::ShortestArc => match &lifted {
            Some(l) => (
                true,
                format!(
                    "lifted errors {l:?}: window narrower than M/2 = {}, sum 0",
                    f64::from(m) / 2.0
                ),
            ),
            None => (
                false,
                "no lift of the angular errors into a window narrower than M/2 with sum exactly 0"
                    .to_string(),
            ),
        },
        AngleUpdate::Paper => (
            all_zero,
            if all_zero {
                "every angular error is 0 (nothing moves)".to_string()
            } else {
                "the `paper` update does not keep Σ z_θ (mod M); only all-zero angular errors are known to be safe".to_string()
            },
        ),
    };
    theorems.push(TheoremResult {
        id: "angular_sound",
        title: match input.update {
            AngleUpdate::ShortestArc => {
                "sound angular condition (shortest-arc): a lift in a window < M/2 with sum 0"
            }
            AngleUpdate::Paper => "sound angular condition (paper update): all angular errors 0",
        },
        holds: sound,
        required: true,
        detail: detail.clone(),
    });
    if !sound {
        reasons.push(match input.update {
            AngleUpdate::ShortestArc => format!(
                "angular errors {:?} (mod {m}) cannot be lifted into a window narrower than M/2 with sum 0{}",
                z.angular,
                if t1a { " (Theorem 1's angular condition holds but is not sufficient)" } else { "" }
            ),
            AngleUpdate::Paper => format!(
                "angle_update = \"paper\" with angular errors {:?}: the paper's update does not keep Σ z_θ (mod M), so Theorem 1's angular condition is not sufficient (docs/model.md §2)",
                z.angular
            ),
        });
    }
}

/// Theorem 2 (the initial state in `S_0`) and Remark 1 (`S_0` not empty); returns `S_0`'s
/// open interval `(lo, hi)`.
pub(super) fn theorem2(
    input: &CheckInput<'_>,
    z: &ZState,
    (i_d_min, i_d_max): (i64, i64),
    theorems: &mut Vec<TheoremResult>,
    reasons: &mut Vec<String>,
) -> (i64, i64) {
    let q = input.quantizer;
    let min_t = input
        .targets
        .iter()
        .map(|c| i64::from(c.k))
        .min()
        .unwrap_or(0);
    let max_t = input
        .targets
        .iter()
        .map(|c| i64::from(c.k))
        .max()
        .unwrap_or(0);
    let lo = i_d_min - min_t;
    let hi = i_d_max - max_t;
    let outside: Vec<usize> = z
        .radial
        .iter()
        .enumerate()
        .filter(|(_, zi)| !(lo < **zi && **zi < hi))
        .map(|(i, _)| i + 1)
        .collect();
    let in_s0 = outside.is_empty();
    theorems.push(TheoremResult {
        id: "theorem2_s0",
        title: "Theorem 2: initial state in S_0 (I(d_min) - min I(r*) < z_r,i < I(d_max) - max I(r*))",
        holds: in_s0,
        required: true,
        detail: format!(
            "z_r = {:?} must lie in the open interval ({lo}, {hi}){}",
            z.radial,
            if in_s0 { String::new() } else { format!("; followers {outside:?} do not") }
        ),
    });
    // Remark 1.
    let nonempty = hi - lo >= 2;
    theorems.push(TheoremResult {
        id: "remark1_nonempty",
        title: "Remark 1: S_0 is not empty",
        holds: nonempty,
        required: true,
        detail: if nonempty {
            format!("integers {}..={} are allowed", lo + 1, hi - 1)
        } else {
            format!(
                "S_0 IS EMPTY: no integer lies strictly between {lo} and {hi}; the quantizer (a = {}) is too coarse for d_min = {}, d_max = {} and these targets, so no initial state is known to be safe",
                q.step_radius(),
                input.d_min,
                input.d_max
            )
        },
    });
    if !nonempty {
        reasons.push(format!(
            "S_0 is empty (Remark 1): no integer lies strictly between {lo} and {hi}; choose a smaller step radius or targets further from d_min and d_max"
        ));
    } else if !in_s0 {
        reasons.push(format!(
            "Theorem 2 fails: radial errors of followers {outside:?} lie outside S_0 = ({lo}, {hi})"
        ));
    }

    (lo, hi)
}

/// Ties of ω (information: the runtime's rule handles them, docs/model.md §1).
pub(super) fn omega_ties(
    input: &CheckInput<'_>,
    radial_span: i64,
    theorems: &mut Vec<TheoremResult>,
) {
    let m = input.quantizer.sectors();
    let max_d = radial_span.max(i64::from(m)).clamp(1, 1 << 16);
    let tie = input.omega.first_tie(max_d);
    theorems.push(TheoremResult {
        id: "omega_ties",
        title: "ω gives no ties (ω·d never a half-integer for a difference d this scenario can have)",
        holds: tie.is_none(),
        required: false,
        detail: match tie {
            None => format!(
                "ω = {} · d is never a half-integer for d in 1..={max_d}",
                input.omega
            ),
            Some(d) => format!(
                "ω = {w} has ties: ω · {d} = {} is a half-integer (d in 1..={max_d} = max(I(d_max) - I(d_min), M)); every step is rounded from the agent's own cell, halves away from zero (round(±{}) = ±{}), which keeps Σ z; eq. 4 read as rounding the new position would differ there (docs/model.md §1)",
                input.omega.get() * d as f64,
                input.omega.get() * d as f64,
                input.omega.round_times(d),
                w = input.omega,
            ),
        },
    });
}
