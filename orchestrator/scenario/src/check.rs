//! The theorem checks of a validated scenario: what `swarm check` prints, for the studies too.

use super::Scenario;
use controller::theorems::{CheckInput, CheckReport, check};

impl Scenario {
    /// The theorem checks (Theorems 1 and 2, the safe target) on the scenario's snapped targets
    /// and initial cells, and the checks of the motion the runtime flies under `schedule`
    /// (chords, any two drones, capture skew, the vehicles' tracking margin: docs/model.md §7).
    pub fn check_under(&self, schedule: controller::Schedule) -> CheckReport {
        let offsets = self.initial_offsets();
        let targets = self.target_cells();
        let displacements: Vec<f64> = self
            .formation
            .targets
            .iter()
            .map(|t| t.displacement_m)
            .collect();
        check(&CheckInput {
            quantizer: self.quantizer,
            omega: self.omega,
            update: self.angle_update,
            d_min: self.safety.d_min,
            d_max: self.safety.d_max,
            targets: &targets,
            initial: &self.initial.cells,
            snap_displacements_m: &displacements,
            flight: Some(self.flight_spec(schedule, &offsets)),
        })
    }
}
