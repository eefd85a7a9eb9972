//! The capture skew of the schedule (docs/model.md §7, "Check `capture_skew`").

use super::{FlightSpec, FlownCheck, Lattice, PerceptionClass, SkewSpec, concurrent_ahead};
use crate::motion::{PathKind, Vec2, norm};
use crate::quantizer::{Cell, wrap_pm_pi};
use crate::schedule::Schedule;

pub(super) fn skew_check(
    l: &Lattice<'_>,
    spec: &FlightSpec<'_>,
    tr: &[(i64, i64)],
    cell: &dyn Fn(usize, i64, i64) -> Cell,
    eps_out: &mut [f64],
) -> FlownCheck {
    let q = l.quantizer;
    let n = l.targets.len();
    let title =
        "the capture skew of the schedule keeps the perception contract of the flown quantizer";
    let c_max = (1..=n).map(|m| concurrent_ahead(m, n)).max().unwrap_or(0);
    let tau = match (spec.schedule, spec.skew) {
        (Schedule::Sequential | Schedule::Parallel, _) | (_, SkewSpec::AtRest) => {
            return FlownCheck {
                id: "capture_skew",
                title,
                holds: true,
                detail: format!(
                    "{}: the drones are at rest while they capture (a round starts when the last motion has ended), so a capture delay moves nothing",
                    spec.schedule.name()
                ),
                reason: None,
            };
        }
        (Schedule::Async, _) if c_max == 0 => {
            return FlownCheck {
                id: "capture_skew",
                title,
                holds: true,
                detail: format!(
                    "async with {n} followers: no other pair can move while a gossip captures (every other pair shares an agent with it), so the skew moves nothing"
                ),
                reason: None,
            };
        }
        (Schedule::Async, SkewSpec::Unbounded) => {
            return FlownCheck {
                id: "capture_skew",
                title,
                holds: false,
                detail: format!(
                    "async: up to {c_max} motions ahead can move a predecessor between the two captures of an estimate, and nothing bounds the capture skew"
                ),
                reason: Some(format!(
                    "run.schedule = \"async\" without run.max_skew_ms: the two captures of an estimate can be any time apart (query latency, rendering and perception.delay_ms add up), while up to {c_max} other pairs move the predecessor; set run.max_skew_ms (the agents then discard an estimate whose captures are further apart) to a value whose error fits the cells"
                )),
            };
        }
        (Schedule::Async, SkewSpec::Bounded { max_skew_s }) => max_skew_s,
    };
    let dk = tr.iter().map(|(a, b)| (b - a).abs()).max().unwrap_or(0);
    let kappa = match spec.path {
        PathKind::Straight => 1.0,
        PathKind::LogPolar => 2.0 * q.step_radius().powf(dk as f64),
    };
    let (rlo, rhi) = l.radial;
    let (alo, ahi) = l.angular;
    let mut worst: Option<(usize, Cell, &'static str, f64, f64)> = None;
    let mut budget = (f64::INFINITY, f64::INFINITY);
    for (i, slot) in eps_out.iter_mut().enumerate().take(n) {
        let eps = concurrent_ahead(i + 1, n) as f64 * kappa * spec.speed_mps * tau;
        *slot = eps;
        if eps == 0.0 {
            continue;
        }
        let e = spec.offsets.get(i).copied().unwrap_or_else(Vec2::zeros);
        for zr in rlo..=rhi {
            for za in alo..=ahi {
                let c = cell(i, zr, za);
                let (x, y) = q.cartesian(c);
                let p = Vec2::new(x, y) + e;
                let r = norm(p);
                let (lo, hi) = q.radial_region(c.k);
                let m_in = (r / lo).ln();
                let m_out = (hi / r).ln();
                let th = p.y.atan2(p.x);
                let m_ang = q.step_angle() / 2.0 - wrap_pm_pi(th - q.angular_value(c.s)).abs();
                let need_in = if eps < r {
                    -(-eps / r).ln_1p()
                } else {
                    f64::INFINITY
                };
                let need_out = (eps / r).ln_1p();
                let need_ang = if eps < r {
                    (eps / r).asin()
                } else {
                    f64::INFINITY
                };
                budget.0 = budget.0.min(m_in.min(m_out) - need_in.max(need_out));
                budget.1 = budget.1.min(m_ang - need_ang);
                for (what, need, have) in [
                    ("radially inward", need_in, m_in),
                    ("radially outward", need_out, m_out),
                    ("in bearing", need_ang, m_ang),
                ] {
                    if need >= have && worst.is_none() {
                        worst = Some((i + 1, c, what, need, have));
                    }
                }
            }
        }
    }
    let eps_max = eps_out.iter().copied().fold(0.0, f64::max);
    let head = format!(
        "async, captures at most run.max_skew_ms = {} ms apart, up to {c_max} motions ahead at {} m/s (κ = {kappa:.3}): estimates off by up to ε = {eps_max:.4} m",
        tau * 1e3,
        spec.speed_mps
    );
    match worst {
        Some((f, c, what, need, have)) => FlownCheck {
            id: "capture_skew",
            title,
            holds: false,
            detail: format!(
                "{head}; follower {f} in {c}: the skew can move the truth {need:.4} {what} against a margin of {have:.4} to its cell's edge"
            ),
            reason: Some(format!(
                "under async the capture skew of run.max_skew_ms = {} ms moves follower {f}'s estimate by up to {:.4} m, which in cell {c} can cross the cell's edge {what}: the contract of the flown quantizer fails; lower run.max_skew_ms or swarm.speed_mps",
                tau * 1e3,
                eps_out[f - 1]
            )),
        },
        None => {
            let (br, ba) = budget;
            let extra = match spec.perception {
                PerceptionClass::Exact => " (exact perception: the skewed truth stays in the true cell)".to_string(),
                PerceptionClass::Contract => " (contract perception: the estimate stays in the cell of the skewed truth, which is the true cell)".to_string(),
                PerceptionClass::Assumed => format!(
                    " (this perception model must keep its own error within what is left: {br:.4} in ln r and {:.3}° in bearing, the contract of a = {:.4}, θ_b = {:.3}°, for the guarantee to hold)",
                    ba.to_degrees(),
                    (2.0 * br).exp(),
                    (2.0 * ba).to_degrees()
                ),
            };
            let ok = spec.perception != PerceptionClass::Assumed || (br > 0.0 && ba > 0.0);
            FlownCheck {
                id: "capture_skew",
                title,
                holds: ok,
                detail: format!("{head}; the disc of radius ε around every reachable position lies inside its cell{extra}"),
                reason: (!ok).then(|| "the capture skew leaves no room for the perception model's own error inside the cells".to_string()),
            }
        }
    }
}
