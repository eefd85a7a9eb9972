//! Which world the camera looks at, and its names on the command line. Uses no other scene
//! module.

use std::fmt;
use std::path::PathBuf;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// Which world the camera looks at.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum Environment {
    /// A planar suburb: streets with markings, sidewalks, houses with pitched roofs, lawns, trees
    /// (after AirSim's `AirSimNH`).
    Neighborhood,
    /// A height field with real relief (±3.2 m around the datum), grass low, rock on steep
    /// slopes, snow high (after `LandscapeMountains`).
    Mountains,
    /// Tall limestone pillars (3–6 m, vertical walls, vegetated tops) over a forest canopy at
    /// the datum (after `ZhangJiajie`).
    Karst,
    /// A ground plane textured from an orthophoto (north up, centred on the world origin,
    /// mirrored beyond its edges).
    Image {
        /// The photo (any format OpenCV reads: PNG, JPEG, ...).
        path: PathBuf,
        /// Ground size of one photo pixel, metres.
        metres_per_pixel: f64,
    },
}

impl Environment {
    /// The name used on the command line and in scenario files.
    pub fn name(&self) -> &'static str {
        match self {
            Environment::Neighborhood => "neighborhood",
            Environment::Mountains => "mountains",
            Environment::Karst => "karst",
            Environment::Image { .. } => "image",
        }
    }

    /// The three procedural environments.
    pub fn procedural() -> [Environment; 3] {
        [
            Environment::Neighborhood,
            Environment::Mountains,
            Environment::Karst,
        ]
    }
}

impl fmt::Display for Environment {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Environment::Image {
                path,
                metres_per_pixel,
            } => {
                write!(f, "image({}, {metres_per_pixel} m/px)", path.display())
            }
            other => f.write_str(other.name()),
        }
    }
}

/// A procedural environment name was not recognised.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "unknown environment `{given}`: expected neighborhood, mountains or karst (an image needs a path)"
)]
pub struct ParseEnvironmentError {
    /// What was given.
    pub given: String,
}

impl FromStr for Environment {
    type Err = ParseEnvironmentError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "neighborhood" => Ok(Environment::Neighborhood),
            "mountains" => Ok(Environment::Mountains),
            "karst" => Ok(Environment::Karst),
            _ => Err(ParseEnvironmentError {
                given: s.to_string(),
            }),
        }
    }
}
