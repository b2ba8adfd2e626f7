//! The parallel-jaw gripper model (SPEC §2, thesis Fig. 3.5).

use serde::{Deserialize, Serialize};

/// A parallel-jaw gripper, all lengths in metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Gripper {
    /// Distance between the two plate centres, `d` (default 0.02 m).
    pub plate_distance: f64,
    /// Plate width along the jaw axis `v`, `w` (default 0.02 m).
    pub plate_width: f64,
    /// Plate thickness along the closing axis `u`, `t` (default 0.005 m).
    pub plate_thickness: f64,
    /// Minimum free depth below the centre under each plate, `ε` (default 0.01 m).
    pub epsilon: f64,
    /// Maximum opening (default 0.04 m); sizes training patches (SPEC §5).
    pub stroke: f64,
}

impl Gripper {
    /// The thesis's gripper (SPEC §2): `d` 0.02 m, `w` 0.02 m, `t` 0.005 m, `ε` 0.01 m, stroke
    /// 0.04 m. The one place these lengths are written.
    pub const DEFAULT: Self =
        Self { plate_distance: 0.02, plate_width: 0.02, plate_thickness: 0.005, epsilon: 0.01, stroke: 0.04 };
}

impl Default for Gripper {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// A gripper parameter that makes no physical sense.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("gripper {name} must be a positive finite length in metres, got {value}")]
pub struct GripperError {
    /// The parameter's name.
    pub name: &'static str,
    /// The rejected value.
    pub value: f64,
}

impl Gripper {
    /// Checks every length is finite and positive (ε may be zero).
    pub fn validate(&self) -> Result<(), GripperError> {
        let fields = [
            ("plate_distance", self.plate_distance, false),
            ("plate_width", self.plate_width, false),
            ("plate_thickness", self.plate_thickness, false),
            ("epsilon", self.epsilon, true),
            ("stroke", self.stroke, false),
        ];
        for (name, value, zero_ok) in fields {
            if !value.is_finite() || value < 0.0 || (!zero_ok && value == 0.0) {
                return Err(GripperError { name, value });
            }
        }
        Ok(())
    }
}
