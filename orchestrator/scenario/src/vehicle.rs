//! `[vehicle]`: how the drones move (the kinematic default or a quadrotor with wind), and the
//! tracking-error margin `check` widens the safe set by.

use super::keys::Keys;
use super::raw::{Num, RawVehicle};
use super::{Safety, ScenarioError};
use controller::vehicle::{QuadrotorParams, VehicleModel, WindParams};
use serde::Serialize;

/// The validated `[vehicle]` section.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct VehicleSection {
    /// `model` and, for a quadrotor, its parameters (with `swarm.altitude_m` as the wind's
    /// altitude).
    #[serde(flatten)]
    pub model: VehicleModel,
    /// `wind_seed`: the seed of the gusts (drone `k`'s are seeded
    /// `controller::vehicle::wind_seed(wind_seed, k)`).
    pub wind_seed: u64,
    /// `tracking_error_m`: the bound on a drone's distance from its commanded position that
    /// `check` widens the safe set by.
    pub tracking_error_m: f64,
}

impl Default for VehicleSection {
    fn default() -> Self {
        Self {
            model: VehicleModel::Kinematic,
            wind_seed: swarm_protocol::seeds::wind_seed(0),
            tracking_error_m: 0.0,
        }
    }
}

const KINEMATIC: &str = "kinematic";
const QUADROTOR: &str = "quadrotor";

/// Validates `[vehicle]`; `altitude_m` is `swarm.altitude_m`, `vision` whether
/// `perception.model = "vision"`, `lock_step` whether the schedule is `sequential` or
/// `parallel`.
pub(super) fn vehicle(
    keys: &Keys<'_>,
    v: RawVehicle,
    seed: u64,
    (altitude_m, vision): (f64, bool),
    safety: Safety,
    lock_step: bool,
) -> Result<VehicleSection, ScenarioError> {
    let model = keys.choice(
        "vehicle.model",
        v.model.as_deref(),
        KINEMATIC,
        &[KINEMATIC, QUADROTOR],
        |m| m,
    )?;
    let half = (safety.d_max - safety.d_min) / 2.0;
    let tracking_error_m = keys.num(
        "vehicle.tracking_error_m",
        v.tracking_error_m,
        0.0,
        |x| (0.0..half).contains(&x),
        &format!("a distance in [0, (safety.d_max − safety.d_min) / 2 = {half}) (metres)"),
    )?;
    let wind_seed = v
        .wind_seed
        .unwrap_or_else(|| swarm_protocol::seeds::wind_seed(seed));
    if model == KINEMATIC {
        let quad_only: [(&str, bool); 12] = [
            ("mass_kg", v.mass_kg.is_some()),
            ("drag_ns_per_m", v.drag_ns_per_m.is_some()),
            ("max_thrust_n", v.max_thrust_n.is_some()),
            ("max_tilt_deg", v.max_tilt_deg.is_some()),
            ("position_gain", v.position_gain.is_some()),
            ("velocity_gain", v.velocity_gain.is_some()),
            (
                "attitude_time_constant_s",
                v.attitude_time_constant_s.is_some(),
            ),
            ("step_s", v.step_s.is_some()),
            ("wind_mps", v.wind_mps.is_some()),
            ("wind_direction_deg", v.wind_direction_deg.is_some()),
            ("turbulence", v.turbulence.is_some()),
            ("wind_seed", v.wind_seed.is_some()),
        ];
        if let Some((key, _)) = quad_only.iter().find(|(_, given)| *given) {
            return Err(keys.err(
                &format!("vehicle.{key}"),
                "(given)",
                "no quadrotor key unless vehicle.model = \"quadrotor\"",
            ));
        }
        return Ok(VehicleSection {
            model: VehicleModel::Kinematic,
            wind_seed,
            tracking_error_m,
        });
    }
    if !lock_step {
        return Err(keys.err(
            "vehicle.model",
            "\"quadrotor\"",
            "\"kinematic\" under run.schedule = \"async\" (the quadrotor flies lock-step rounds only)",
        ));
    }
    let d = QuadrotorParams::DEFAULT;
    let num = |key: &str, v: Option<Num>, default: f64| -> Result<f64, ScenarioError> {
        // Every number finite; the ranges are the model's own (named below).
        keys.num(
            &format!("vehicle.{key}"),
            v,
            default,
            |_| true,
            "a finite number",
        )
    };
    let params = QuadrotorParams {
        mass_kg: num("mass_kg", v.mass_kg, d.mass_kg)?,
        drag_ns_per_m: num("drag_ns_per_m", v.drag_ns_per_m, d.drag_ns_per_m)?,
        max_thrust_n: num(
            "max_thrust_n",
            v.max_thrust_n,
            2.0 * v.mass_kg.map_or(d.mass_kg, |m| m.0) * controller::vehicle::quadrotor::G,
        )?,
        max_tilt_deg: max_tilt(keys, v.max_tilt_deg, d.max_tilt_deg, vision)?,
        position_gain: num("position_gain", v.position_gain, d.position_gain)?,
        velocity_gain: num("velocity_gain", v.velocity_gain, d.velocity_gain)?,
        attitude_time_constant_s: num(
            "attitude_time_constant_s",
            v.attitude_time_constant_s,
            d.attitude_time_constant_s,
        )?,
        step_s: num("step_s", v.step_s, d.step_s)?,
        altitude_m,
        wind: WindParams {
            speed_mps: num("wind_mps", v.wind_mps, 0.0)?,
            direction_deg: num("wind_direction_deg", v.wind_direction_deg, 0.0)?,
            turbulence: v.turbulence.unwrap_or(true),
        },
    };
    params
        .validate()
        .map_err(|e| keys.err(&format!("vehicle.{}", e.field), e.value, &e.expected))?;
    Ok(VehicleSection {
        model: VehicleModel::Quadrotor(params),
        wind_seed,
        tracking_error_m,
    })
}

/// `vehicle.max_tilt_deg`: with `vision` perception the camera renders tilts up to
/// [`vision::attitude::MAX_TILT_DEG`], so that is the default there and a larger value is
/// refused (a tilt beyond it would be rendered clamped, not as flown).
fn max_tilt(
    keys: &Keys<'_>,
    v: Option<Num>,
    default: f64,
    vision: bool,
) -> Result<f64, ScenarioError> {
    let camera = vision::attitude::MAX_TILT_DEG;
    if !vision {
        return keys.num(
            "vehicle.max_tilt_deg",
            v,
            default,
            |_| true,
            "a finite number",
        );
    }
    keys.num(
        "vehicle.max_tilt_deg",
        v,
        default.min(camera),
        |x| x <= camera,
        &format!(
            "at most {camera} degrees with perception.model = \"vision\" (the camera renders tilts up to {camera}°)"
        ),
    )
}

#[cfg(test)]
mod tests {
    use crate::parse_test_scenario as parse;
    use controller::vehicle::VehicleModel;

    #[test]
    fn the_default_vehicle_is_kinematic_and_a_quadrotor_takes_its_keys() {
        let s = parse("").expect("valid");
        assert_eq!(s.vehicle.model, VehicleModel::Kinematic);
        assert_eq!(s.vehicle.tracking_error_m, 0.0);
        let s = parse(
            "seed = 3\n[swarm]\naltitude_m = 25\n[vehicle]\nmodel = \"quadrotor\"\nmass_kg = 2\nwind_mps = 7.5\nposition_gain = 9\n",
        )
        .expect("valid");
        let VehicleModel::Quadrotor(p) = s.vehicle.model else {
            panic!("{:?}", s.vehicle.model)
        };
        assert_eq!((p.mass_kg, p.position_gain, p.altitude_m), (2.0, 9.0, 25.0));
        assert_eq!(p.wind.speed_mps, 7.5);
        assert!((p.max_thrust_n - 4.0 * controller::vehicle::quadrotor::G).abs() < 1e-12);
        assert_eq!(s.vehicle.wind_seed, swarm_protocol::seeds::wind_seed(3));
        let json = serde_json::to_value(&s).expect("json");
        assert_eq!(json["vehicle"]["model"], "quadrotor");
        assert_eq!(json["vehicle"]["wind"]["speed_mps"], 7.5);
        assert_eq!(json["vehicle"]["wind_seed"], s.vehicle.wind_seed);
    }

    #[test]
    fn a_tilting_camera_makes_the_contract_an_assumption_unless_the_estimates_de_rotate() {
        use controller::flown::PerceptionClass;
        let class = |text: &str| {
            let s = parse(text).expect("valid");
            s.flight_spec(s.run.schedule, &[]).perception
        };
        let exact = "[perception]\nmodel = \"exact\"\n";
        assert_eq!(class(exact), PerceptionClass::Exact);
        let quad = format!("{exact}[vehicle]\nmodel = \"quadrotor\"\n");
        assert_eq!(class(&quad), PerceptionClass::Assumed);
        let derotated = quad.replace(
            "model = \"exact\"\n",
            "model = \"exact\"\nuse_attitude = true\n",
        );
        assert_eq!(class(&derotated), PerceptionClass::Exact);
    }

    #[test]
    fn with_vision_the_tilt_limit_is_the_cameras_and_a_larger_one_is_refused() {
        let quad = "[vehicle]\nmodel = \"quadrotor\"\n";
        let tilt = |text: &str| match parse(text).expect("valid").vehicle.model {
            VehicleModel::Quadrotor(p) => p.max_tilt_deg,
            VehicleModel::Kinematic => panic!("a quadrotor"),
        };
        let vision = "[perception]\nmodel = \"vision\"\n";
        assert_eq!(tilt(quad), 35.0);
        assert_eq!(tilt(&format!("{vision}{quad}")), 30.0);
        assert_eq!(tilt(&format!("{vision}{quad}max_tilt_deg = 20\n")), 20.0);
        let e = parse(&format!("{vision}{quad}max_tilt_deg = 35\n"))
            .expect_err("beyond the camera's tilts")
            .to_string();
        assert!(
            e.contains("vehicle.max_tilt_deg") && e.contains("35") && e.contains("at most 30"),
            "{e}"
        );
    }

    #[test]
    fn bad_vehicle_keys_are_named_with_their_value_and_what_was_expected() {
        for (text, want) in [
            (
                "[vehicle]\nmodel = \"helicopter\"\n",
                "vehicle.model = \"helicopter\"",
            ),
            ("[vehicle]\nmass_kg = 2\n", "vehicle.mass_kg"),
            (
                "[vehicle]\nmodel = \"quadrotor\"\nmass_kg = -1\n",
                "vehicle.mass_kg = -1",
            ),
            (
                "[vehicle]\nmodel = \"quadrotor\"\nmax_thrust_n = 5\n",
                "vehicle.max_thrust_n = 5: expected a thrust > the weight",
            ),
            (
                "[vehicle]\nmodel = \"quadrotor\"\nmax_tilt_deg = 120\n",
                "vehicle.max_tilt_deg = 120",
            ),
            (
                "[vehicle]\nmodel = \"quadrotor\"\nposition_gain = 0\n",
                "vehicle.position_gain = 0",
            ),
            (
                "[vehicle]\nmodel = \"quadrotor\"\nstep_s = 0.5\n",
                "vehicle.step_s = 0.5",
            ),
            (
                "[vehicle]\nmodel = \"quadrotor\"\nwind_mps = 100\n",
                "vehicle.wind_mps = 100",
            ),
            (
                "[vehicle]\nmodel = \"quadrotor\"\nwind_mps = nan\n",
                "vehicle.wind_mps = NaN",
            ),
            (
                "[vehicle]\ntracking_error_m = 9.5\n",
                "vehicle.tracking_error_m = 9.5: expected a distance in [0, (safety.d_max − safety.d_min) / 2 = 9)",
            ),
            (
                "[vehicle]\nmodel = \"quadrotor\"\n[run]\nschedule = \"async\"\n",
                "vehicle.model = \"quadrotor\"",
            ),
            ("[vehicle]\nmodel = \"quadrotor\"\ngain = 3\n", "gain"),
        ] {
            let e = parse(text).expect_err(text).to_string();
            assert!(e.contains(want), "{text}: {e}");
        }
    }
}
