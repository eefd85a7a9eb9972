//! The drone's body: its true position and its kinematics (a speed limit).
//!
//! The body is the only holder of the agent's true position. It moves by commanded
//! displacements along a [`PathKind`] path; the time a move takes at the speed limit is
//! `length / max_speed`.

use crate::motion::{PathKind, Vec2, add, norm};

/// A move that cannot be executed.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum MoveError {
    /// The displacement is not finite.
    #[error("displacement ({dx}, {dy}) is not finite")]
    NotFinite {
        /// x.
        dx: f64,
        /// y.
        dy: f64,
    },
}

/// The true pose and kinematics of one drone.
#[derive(Debug, Clone, PartialEq)]
pub struct Body {
    position: Vec2,
    altitude_m: f64,
    max_speed_mps: f64,
    travelled_m: f64,
}

impl Body {
    /// A body at `position` (world metres), flying at `altitude_m`, with a speed limit.
    pub fn new(position: Vec2, altitude_m: f64, max_speed_mps: f64) -> Self {
        Self {
            position,
            altitude_m,
            max_speed_mps,
            travelled_m: 0.0,
        }
    }

    /// The true position (world metres).
    pub fn position(&self) -> Vec2 {
        self.position
    }

    /// The altitude, metres.
    pub fn altitude_m(&self) -> f64 {
        self.altitude_m
    }

    /// Total path length flown, metres.
    pub fn travelled_m(&self) -> f64 {
        self.travelled_m
    }

    /// Moves along `kind` so that the relative position believed to be `from` becomes `to`:
    /// the body is displaced by `to - from`. Returns the path length and the time it takes at
    /// the speed limit, seconds.
    pub fn move_along(
        &mut self,
        kind: PathKind,
        from: Vec2,
        to: Vec2,
    ) -> Result<(f64, f64), MoveError> {
        let d = kind.displacement(from, to, 1.0);
        if !(d[0].is_finite() && d[1].is_finite()) {
            return Err(MoveError::NotFinite { dx: d[0], dy: d[1] });
        }
        let length = kind.length(from, to);
        self.position = add(self.position, d);
        self.travelled_m += length;
        Ok((length, length / self.max_speed_mps))
    }

    /// Follows the movers ahead: a rigid displacement `d` (already flown along with them).
    pub fn follow(&mut self, d: Vec2) -> Result<(), MoveError> {
        if !(d[0].is_finite() && d[1].is_finite()) {
            return Err(MoveError::NotFinite { dx: d[0], dy: d[1] });
        }
        self.position = add(self.position, d);
        self.travelled_m += norm(d);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_move_takes_its_length_over_the_speed_limit() {
        let mut b = Body::new([0.0, 0.0], 12.0, 2.0);
        let (len, secs) = b
            .move_along(PathKind::Straight, [5.0, 0.0], [5.0, 4.0])
            .expect("finite");
        assert_eq!((len, secs), (4.0, 2.0));
        assert_eq!(b.position(), [0.0, 4.0]);
    }

    #[test]
    fn a_non_finite_move_is_refused_and_the_body_stays_put() {
        let mut b = Body::new([1.0, 1.0], 12.0, 2.0);
        assert!(b.follow([f64::NAN, 0.0]).is_err());
        assert_eq!(b.position(), [1.0, 1.0]);
    }
}
