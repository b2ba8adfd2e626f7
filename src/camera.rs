//! The pinhole camera: focal length, depth units, projection and calibration (SPEC §1–§2).

use serde::{Deserialize, Serialize};

/// Default focal length in pixels: the SR300 depth camera at 640×480 (SPEC §2).
pub const DEFAULT_FX: f64 = 475.0;
/// Default depth scale: millimetre units (SPEC §1).
pub const DEFAULT_DEPTH_SCALE: f64 = 0.001;

/// A pinhole depth camera looking straight down.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    /// Focal length in pixels.
    pub fx: f64,
    /// Metres per depth unit of the 16-bit depth image.
    pub depth_scale: f64,
}

impl Default for Camera {
    fn default() -> Self {
        Self { fx: DEFAULT_FX, depth_scale: DEFAULT_DEPTH_SCALE }
    }
}

/// Errors of the camera model.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CameraError {
    /// fx or the depth scale is not a positive finite number.
    #[error("{name} must be a positive finite number, got {value}")]
    Invalid {
        /// The parameter's name.
        name: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// The calibration got no usable measurement.
    #[error("calibration needs at least one measurement with positive depth and length")]
    NoMeasurements,
}

impl Camera {
    /// A camera after checking both parameters.
    pub fn new(fx: f64, depth_scale: f64) -> Result<Self, CameraError> {
        for (name, value) in [("fx", fx), ("depth_scale", depth_scale)] {
            if !value.is_finite() || value <= 0.0 {
                return Err(CameraError::Invalid { name, value });
            }
        }
        Ok(Self { fx, depth_scale })
    }

    /// The length in pixels of `metres` seen at depth `z` metres: `fx·L/z` (SPEC §2).
    pub fn pixels(&self, metres: f64, z: f64) -> f64 {
        self.fx * metres / z
    }

    /// The length in metres of `pixels` seen at depth `z` metres: `pixels·z/fx`.
    pub fn metres(&self, pixels: f64, z: f64) -> f64 {
        pixels * z / self.fx
    }
}

/// One calibration measurement: an object of known length seen at a known depth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Measurement {
    /// Depth in metres.
    pub depth: f64,
    /// Measured length in pixels.
    pub pixels: f64,
    /// True length in metres.
    pub length: f64,
}

/// Fits `fx` to measurements by least squares on `p = fx·L/z`:
/// `fx = Σ pᵢaᵢ / Σ aᵢ²` with `aᵢ = Lᵢ/zᵢ` (SPEC §2, replacing the thesis's `α̂ = Σ pᵢ/dᵢ`).
pub fn calibrate_fx(measurements: &[Measurement]) -> Result<f64, CameraError> {
    let (mut num, mut den) = (0.0, 0.0);
    for m in measurements {
        if m.depth > 0.0 && m.length > 0.0 && m.depth.is_finite() && m.pixels.is_finite() {
            let a = m.length / m.depth;
            num += m.pixels * a;
            den += a * a;
        }
    }
    if den == 0.0 {
        return Err(CameraError::NoMeasurements);
    }
    Ok(num / den)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projection_is_pinhole() {
        let cam = Camera::default();
        assert!((cam.pixels(0.02, 0.5) - 19.0).abs() < 1e-12);
        assert!((cam.metres(19.0, 0.5) - 0.02).abs() < 1e-12);
        assert!(Camera::new(0.0, 0.001).is_err());
        assert!(Camera::new(475.0, f64::NAN).is_err());
    }

    #[test]
    fn calibration_recovers_fx() {
        let fx = 619.87;
        let ms: Vec<Measurement> = [(0.4, 0.05), (0.6, 0.02), (0.8, 0.1)]
            .iter()
            .map(|&(depth, length)| Measurement { depth, length, pixels: fx * length / depth })
            .collect();
        assert!((calibrate_fx(&ms).unwrap() - fx).abs() < 1e-9);
        // Noisy pixels: the fit is the least-squares one, between the extremes.
        let mut noisy = ms.clone();
        noisy[0].pixels += 2.0;
        let f = calibrate_fx(&noisy).unwrap();
        assert!(f > fx && f < fx + 10.0);
        assert_eq!(calibrate_fx(&[]), Err(CameraError::NoMeasurements));
    }
}
