//! Tests of the wind study: a small sweep of real in-process launches.

use super::*;

/// Four followers of the embedded default scenario (`check` calls seeds 1 and 2 guaranteed),
/// estimates de-rotated by the IMU (no tilt shift: the windy trials converge, and quickly).
fn four() -> &'static [String] {
    static SETS: std::sync::OnceLock<Vec<String>> = std::sync::OnceLock::new();
    SETS.get_or_init(|| {
        vec![
            "swarm.followers=4".to_owned(),
            "perception.use_attitude=true".to_owned(),
        ]
    })
}

fn plan(winds: Vec<f64>, gains: Vec<f64>, trials: usize) -> WindPlan<'static> {
    WindPlan {
        path: None,
        overrides: four(),
        winds,
        gains,
        trials,
        seed: 1,
        max_rounds: 400,
    }
}

#[test]
fn a_calm_stiff_sweep_is_safe_and_converges_and_the_same_seed_repeats_it() -> anyhow::Result<()> {
    let p = plan(vec![0.0, 8.0], vec![3.0], 2);
    let cells = wind_sweep(&p, &|_| {})?;
    assert_eq!(cells.len(), 2);
    let calm = &cells[0];
    assert!(calm.guaranteed() > 0, "{calm:?}");
    assert_eq!(calm.safe_and_converged(), 1.0, "{calm:?}");
    // Calm air: the drones lean only to accelerate; de-rotated, no estimate leaves its cell.
    assert!(calm.max_tilt_deg() > 0.0);
    assert_eq!(calm.violation_rate(), 0.0);
    let windy = &cells[1];
    assert!(
        windy.max_path_error_m(0) > calm.max_path_error_m(0),
        "{cells:?}"
    );
    assert_eq!(wind_sweep(&p, &|_| {})?, cells, "seeded");
    let margins = wind_margins(&p, &cells)?;
    assert_eq!(margins.len(), 1);
    let m = &margins[0];
    assert_eq!(m.wind_mps, 8.0);
    assert!((m.tracking_error_m - MARGIN_FACTOR * windy.max_path_error_m(0)).abs() < 1e-12);
    let table = wind_table(&cells, &margins);
    assert!(
        table.contains("| 8 | 3 |") && table.contains("guaranteed"),
        "{table}"
    );
    let csv = wind_csv(&cells);
    assert_eq!(csv.lines().count(), 1 + 4, "{csv}");
    Ok(())
}

#[test]
fn a_margin_beyond_the_room_to_d_min_is_not_guaranteed() -> anyhow::Result<()> {
    let mut p = plan(vec![0.0], vec![2.0], 1);
    p.overrides = &[];
    p.seed = 0;
    // The default scenario's closest flown chord is 2.819 m, d_min = 2 m.
    let ok = p.scenario(0.0, 2.0, 0, 0.5)?;
    assert_eq!(ok.check_under(ok.run.schedule).verdict, Verdict::Guaranteed);
    let bad = p.scenario(0.0, 2.0, 0, 0.9)?;
    assert_eq!(
        bad.check_under(bad.run.schedule).verdict,
        Verdict::NotGuaranteed
    );
    Ok(())
}
