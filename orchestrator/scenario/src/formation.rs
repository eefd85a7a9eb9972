//! `[formation]`: the target shape and the targets, one per follower, snapped to the lattice.

use super::ScenarioError;
use super::keys::Keys;
use super::raw::RawFormation;
use controller::{Cell, LogPolarQuantizer, Polar};
use std::f64::consts::PI;

/// How `[formation]` places the targets: `shape` in the scenario file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Shape {
    /// All followers in a straight line.
    Line,
    /// Alternating on two arms at `heading ± half_angle`.
    V,
    /// Leader and followers equally spaced on a circle.
    Circle,
    /// Targets listed one by one.
    Explicit,
}

impl Shape {
    /// Every shape, in the order error messages list them.
    pub const ALL: [Shape; 4] = [Shape::Line, Shape::V, Shape::Circle, Shape::Explicit];

    /// The name in scenario files.
    pub fn name(self) -> &'static str {
        match self {
            Shape::Line => "line",
            Shape::V => "v",
            Shape::Circle => "circle",
            Shape::Explicit => "explicit",
        }
    }
}

/// One target as given and as snapped to the lattice.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct SnappedTarget {
    /// The value given (or derived from the shape); for targets given as cells, the cell value.
    pub given: Polar,
    /// The lattice cell `Q(given)`, or the cell as given: the controller's target `y*`.
    pub cell: Cell,
    /// The cell's value.
    pub snapped: Polar,
    /// Distance between the given and the snapped value, metres.
    pub displacement_m: f64,
}

/// `[formation]`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Formation {
    /// How the targets were given.
    pub shape: Shape,
    /// Spacing between consecutive drones, metres (line, v, circle).
    pub spacing_m: f64,
    /// Direction of the formation, degrees, world frame (0 = +x).
    pub heading_deg: f64,
    /// Half opening angle of a V, degrees.
    pub half_angle_deg: f64,
    /// Target relative positions, snapped (one per follower).
    pub targets: Vec<SnappedTarget>,
}

/// Reads `[formation]` for `n` followers on the lattice `q`.
pub(super) fn formation(
    keys: &Keys<'_>,
    f: RawFormation,
    q: &LogPolarQuantizer,
    n: usize,
) -> Result<Formation, ScenarioError> {
    let default_shape = if f.targets.is_some() {
        Shape::Explicit
    } else {
        Shape::Line
    };
    let shape = keys.choice(
        "formation.shape",
        f.shape.as_deref(),
        default_shape,
        &Shape::ALL,
        Shape::name,
    )?;
    let spacing_m = keys.num(
        "formation.spacing_m",
        f.spacing_m,
        5.0,
        |x| x > 0.0,
        "a number > 0 (metres)",
    )?;
    let heading_deg = keys.num(
        "formation.heading_deg",
        f.heading_deg,
        0.0,
        |_| true,
        "a finite number (degrees)",
    )?;
    let half_angle_deg = keys.num(
        "formation.half_angle_deg",
        f.half_angle_deg,
        30.0,
        |x| x > 0.0 && x < 90.0,
        "a number in (0, 90) (degrees)",
    )?;
    let given: Vec<(Polar, Option<Cell>)> = if shape == Shape::Explicit {
        let Some(targets) = f.targets else {
            return Err(keys.err(
                "formation.targets",
                "(missing)",
                "a list of targets when formation.shape = \"explicit\"",
            ));
        };
        if targets.len() != n {
            return Err(keys.err(
                "formation.targets",
                format!("a list of {}", targets.len()),
                &format!("one target per follower (swarm.followers = {n})"),
            ));
        }
        let mut given = Vec::with_capacity(n);
        for (i, p) in targets.iter().enumerate() {
            let (polar, cell) = keys.point(&format!("formation.targets[{i}]"), p, q)?;
            given.push((polar, Some(cell)));
        }
        given
    } else {
        if f.targets.is_some() {
            return Err(keys.err(
                "formation.targets",
                "(a list)",
                &format!(
                    "no targets list unless formation.shape = \"explicit\" (shape is \"{}\")",
                    shape.name()
                ),
            ));
        }
        shape_offsets(shape, n, spacing_m, heading_deg, half_angle_deg)
            .into_iter()
            .map(|p| (p, None))
            .collect()
    };
    let mut targets = Vec::with_capacity(n);
    for (i, (polar, cell)) in given.into_iter().enumerate() {
        let cell = match cell {
            Some(c) => c,
            None => q.cell(polar).map_err(|e| {
                keys.err(
                    &format!("formation (target of follower {})", i + 1),
                    format!("r={}", polar.r),
                    &e.to_string(),
                )
            })?,
        };
        let snapped = q.value(cell);
        let (gx, gy) = polar.to_cartesian();
        let (sx, sy) = snapped.to_cartesian();
        targets.push(SnappedTarget {
            given: polar,
            cell,
            snapped,
            displacement_m: (gx - sx).hypot(gy - sy),
        });
    }
    Ok(Formation {
        shape,
        spacing_m,
        heading_deg,
        half_angle_deg,
        targets,
    })
}

/// The relative positions `y_i = p_i - p_{i-1}` (`i = 1..=n`) of a `line`, `v` or `circle`
/// with the leader at `p_0 = 0`.
fn shape_offsets(
    shape: Shape,
    n: usize,
    spacing_m: f64,
    heading_deg: f64,
    half_angle_deg: f64,
) -> Vec<Polar> {
    let unit = |deg: f64| {
        let t = deg.to_radians();
        (t.cos(), t.sin())
    };
    let mut pos = vec![(0.0f64, 0.0f64); n + 1];
    for (i, p) in pos.iter_mut().enumerate().skip(1) {
        *p = match shape {
            Shape::Line => {
                let (ux, uy) = unit(heading_deg);
                (ux * spacing_m * i as f64, uy * spacing_m * i as f64)
            }
            Shape::V => {
                let side = if i % 2 == 1 { 1.0 } else { -1.0 };
                let (ux, uy) = unit(heading_deg + side * half_angle_deg);
                let d = spacing_m * i.div_ceil(2) as f64;
                (ux * d, uy * d)
            }
            Shape::Circle | Shape::Explicit => {
                // Circle through all N+1 drones, chord = spacing.
                let step = 2.0 * PI / (n + 1) as f64;
                let radius = spacing_m / (2.0 * (step / 2.0).sin());
                let h = heading_deg.to_radians();
                let c = (radius * h.cos(), radius * h.sin());
                let a0 = h + PI;
                let a = a0 + step * i as f64;
                (c.0 + radius * a.cos(), c.1 + radius * a.sin())
            }
        };
    }
    pos.windows(2)
        .map(|w| Polar::from_cartesian(w[1].0 - w[0].0, w[1].1 - w[0].1))
        .collect()
}

#[cfg(test)]
mod tests {
    use controller::Cell;

    use crate::parse_test_scenario as parse;

    #[test]
    fn polar_targets_are_snapped_and_cells_are_taken_as_given() {
        let s = parse(
            "[swarm]\nfollowers = 2\n[formation]\nshape = \"explicit\"\ntargets = [{ r = 5.0, theta_deg = 0 }, { k = 3, s = 4 }]\n[initial]\nkind = \"explicit\"\nz_radial = [1, -1]\n",
        )
        .expect("valid");
        assert_eq!(s.formation.targets[0].cell, Cell::new(7, 0));
        assert!(s.formation.targets[0].displacement_m > 0.0);
        assert_eq!(s.formation.targets[1].cell, Cell::new(3, 4));
        assert_eq!(s.z_radial(), vec![1, -1]);
        assert_eq!(s.z_angular(), vec![0, 0]);
    }

    #[test]
    fn a_target_with_mixed_forms_is_rejected() {
        let e = parse("[swarm]\nfollowers = 2\n[formation]\ntargets = [{ r = 5.0, k = 1 }, { k = 3, s = 4 }]\n")
            .expect_err("invalid");
        assert!(e.to_string().contains("formation.targets[0]"), "{e}");
    }

    #[test]
    fn every_shape_yields_one_target_per_follower() {
        for shape in ["line", "v", "circle"] {
            let s = parse(&format!(
                "[swarm]\nfollowers = 5\n[formation]\nshape = \"{shape}\"\n"
            ))
            .expect("valid");
            assert_eq!(s.formation.targets.len(), 5);
            for t in &s.formation.targets {
                assert!(
                    (t.given.r - 5.0).abs() < 1e-9 || shape == "v",
                    "{shape}: {:?}",
                    t.given
                );
            }
        }
    }
}
