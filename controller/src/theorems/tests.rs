//! The theorem checks' tests.

use super::*;

fn input<'a>(
    q: LogPolarQuantizer,
    update: AngleUpdate,
    targets: &'a [Cell],
    initial: &'a [Cell],
) -> CheckInput<'a> {
    CheckInput {
        quantizer: q,
        omega: Omega::new(0.6).expect("valid"),
        update,
        d_min: 2.0,
        d_max: 20.0,
        targets,
        initial,
        snap_displacements_m: &[],
        flight: None,
    }
}

#[test]
fn a_zero_sum_state_inside_s0_is_guaranteed() -> Result<(), crate::QuantizerError> {
    let q = LogPolarQuantizer::new(1.25, 16)?;
    let t = [Cell::new(7, 0); 3];
    let i = [Cell::new(8, 1), Cell::new(6, 15), Cell::new(7, 0)];
    let r = check(&input(q, AngleUpdate::ShortestArc, &t, &i));
    assert_eq!(r.verdict, Verdict::Guaranteed, "{:?}", r.reasons);
    assert!(r.reasons.is_empty());
    assert!(r.theorem3.applies);
    // Δ = max(I(20) - I(2), 15) = max(13 - 3, 15) = 15.
    assert_eq!(r.theorem3.delta, 15);
    assert!((r.theorem3.bound_steps - 225.0 / 8.0 * (3.0 * 8.0 * 2.0) / 4.0).abs() < 1e-9);
    Ok(())
}

#[test]
fn two_followers_get_the_exact_steps_not_the_transcribed_bound()
-> Result<(), Box<dyn std::error::Error>> {
    let omega = Omega::new(0.6)?;
    // z = (1, -1): d = 2, one step (round(1.2) = 1 each); B(2) = 4/8 · 2·3·1/4 = 0.75.
    assert_eq!(two_follower_steps(omega, 2), Some(1));
    assert!((theorem3_bound(2, 2) - 0.75).abs() < 1e-12);
    // d = 6: round(3.6) = 4 each way, d = -2, then 0: two steps.
    assert_eq!(two_follower_steps(omega, 6), Some(2));
    let q = LogPolarQuantizer::new(1.25, 16)?;
    let t = [Cell::new(7, 0); 2];
    let r = check(&input(q, AngleUpdate::ShortestArc, &t, &t));
    let t3 = &r.theorem3;
    assert!(t3.exact_two_followers);
    // Every even difference within the spans reaches 0, the worst in 2 steps (checked by
    // iterating eq. 5 on the pair).
    for span in [t3.radial_span, t3.angular_span] {
        for d in (0..=span).step_by(2) {
            let (mut a, mut b) = (d / 2, -(d / 2));
            let mut steps = 0;
            while a != 0 || b != 0 {
                let step = omega.round_times(b - a);
                (a, b) = (a + step, b - step);
                steps += 1;
                assert!(steps < 100);
            }
            assert!(steps as f64 <= t3.proven_bound_steps, "d = {d}: {steps}");
        }
    }
    Ok(())
}

#[test]
fn the_proven_theorem3_bound_is_the_sum_of_the_two_coordinates_bounds()
-> Result<(), crate::QuantizerError> {
    let q = LogPolarQuantizer::new(1.25, 16)?;
    let t = [Cell::new(7, 0); 3];
    let r = check(&input(q, AngleUpdate::ShortestArc, &t, &t));
    let t3 = &r.theorem3;
    // Δ_r = 10, Δ_θ = 15, N = 3: N(N²-1)(N-1)/4 = 12.
    assert_eq!((t3.radial_span, t3.angular_span), (10, 15));
    assert!((t3.radial_bound_steps - 100.0 / 8.0 * 12.0).abs() < 1e-9);
    assert!((t3.angular_bound_steps - 225.0 / 8.0 * 12.0).abs() < 1e-9);
    assert!((t3.proven_bound_steps - 325.0 / 8.0 * 12.0).abs() < 1e-9);
    assert!(t3.proven_bound_steps > t3.bound_steps);
    Ok(())
}

#[test]
fn an_omega_with_ties_is_mentioned_and_one_without_is_not() -> Result<(), Box<dyn std::error::Error>>
{
    let q = LogPolarQuantizer::new(1.25, 16)?;
    let t = [Cell::new(7, 0); 2];
    let mut i = input(q, AngleUpdate::ShortestArc, &t, &t);
    let r = check(&i);
    assert!(
        r.get("omega_ties").is_some_and(|t| t.holds),
        "ω = 0.6 has no ties"
    );
    i.omega = Omega::new(0.625)?;
    let r = check(&i);
    let ties = r.get("omega_ties").ok_or("no omega_ties check")?;
    assert!(!ties.holds && !ties.required);
    assert!(ties.detail.contains("ω · 4 = 2.5"), "{}", ties.detail);
    assert_eq!(
        r.verdict,
        Verdict::Guaranteed,
        "ties do not change the verdict"
    );
    Ok(())
}

#[test]
fn the_angular_counterexample_is_not_guaranteed_though_the_papers_condition_holds()
-> Result<(), crate::QuantizerError> {
    let q = LogPolarQuantizer::new(1.25, 8)?;
    let t = [Cell::new(7, 0); 2];
    let i = [Cell::new(7, 1), Cell::new(7, 7)];
    let r = check(&input(q, AngleUpdate::Paper, &t, &i));
    assert_eq!(r.verdict, Verdict::NotGuaranteed);
    assert!(r.get("theorem1_angular_paper").is_some_and(|t| t.holds));
    assert!(r.get("angular_sound").is_some_and(|t| !t.holds));
    assert!(r.reasons.iter().any(|s| s.contains("paper")));
    Ok(())
}

#[test]
fn a_coarse_quantizer_makes_s0_empty_and_says_so() -> Result<(), crate::QuantizerError> {
    let q = LogPolarQuantizer::new(4.0, 8)?;
    let t = [Cell::new(1, 0); 2];
    let r = check(&input(q, AngleUpdate::ShortestArc, &t, &t));
    assert_eq!(r.verdict, Verdict::NotGuaranteed);
    assert!(r.get("remark1_nonempty").is_some_and(|t| !t.holds));
    assert!(r.reasons.iter().any(|s| s.contains("S_0 is empty")));
    Ok(())
}

#[test]
fn every_failing_condition_is_a_reason() -> Result<(), crate::QuantizerError> {
    let q = LogPolarQuantizer::new(1.25, 16)?;
    let t = [Cell::new(7, 0); 2];
    // z_r = (13, -19): radial sum -6; angular (4, 4) not liftable with sum 0; both
    // followers beyond S_0 = (I(2) - 7, I(20) - 7) = (-4, 6). Exactly these three reasons,
    // in the order the checks run, each naming its numbers.
    let i = [Cell::new(20, 4), Cell::new(-12, 4)];
    let r = check(&input(q, AngleUpdate::ShortestArc, &t, &i));
    assert_eq!(r.verdict, Verdict::NotGuaranteed);
    assert_eq!(r.reasons.len(), 3, "{:?}", r.reasons);
    assert!(
        r.reasons[0].starts_with("Theorem 1 radial condition fails: Σ z_r = -6 ≠ 0")
            && r.reasons[0].contains("L = -3"),
        "{:?}",
        r.reasons
    );
    assert!(
        r.reasons[1].starts_with("angular errors [4, 4] (mod 16) cannot be lifted"),
        "{:?}",
        r.reasons
    );
    assert!(
        r.reasons[2].contains("followers [1, 2] lie outside S_0 = (-4, 6)"),
        "{:?}",
        r.reasons
    );
    Ok(())
}
