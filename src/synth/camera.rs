//! The pinhole camera a scene is rendered through: focal length, principal point at the
//! image centre (SPEC §2) and an orientation relative to the up frame (straight down, or a
//! little tilted). Rays are expressed in the up frame as slopes `(a, b)` per unit of world
//! depth, which is what the tote and the parts are cast against.

use super::SynthParams;

/// A camera: image size, focal length and its rotation from camera to up frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Camera {
    /// Image width in pixels.
    pub(super) w: usize,
    /// Image height in pixels.
    pub(super) h: usize,
    /// Focal length in pixels.
    pub(super) fx: f64,
    /// Camera-to-up-frame rotation (row-major); `None` looks straight down.
    pub(super) tilt: Option<[[f64; 3]; 3]>,
}

/// One pixel's ray: slopes in the up frame (`X = a·Z`, `Y = b·Z` at world depth `Z`) and the
/// factor turning world depth into camera depth (the depth image's value).
#[derive(Debug, Clone, Copy)]
pub(super) struct Ray {
    /// X slope in the up frame.
    pub(super) a: f64,
    /// Y slope in the up frame.
    pub(super) b: f64,
    /// Camera depth per unit of world depth (1 for a camera looking straight down).
    pub(super) to_camera: f64,
}

impl Camera {
    /// The camera of `params`, straight down (the classic look).
    pub(super) fn straight(p: &SynthParams) -> Self {
        Self { w: p.width as usize, h: p.height as usize, fx: p.fx, tilt: None }
    }

    /// A camera tilted by `angle` radians about the horizontal axis at `azimuth`.
    pub(super) fn tilted(w: usize, h: usize, fx: f64, angle: f64, azimuth: f64) -> Self {
        // Rodrigues' rotation about the unit axis (cos az, sin az, 0).
        let (kx, ky) = (azimuth.cos(), azimuth.sin());
        let (s, c) = angle.sin_cos();
        let v = 1.0 - c;
        let rot =
            [[c + kx * kx * v, kx * ky * v, ky * s], [kx * ky * v, c + ky * ky * v, -kx * s], [-ky * s, kx * s, c]];
        Self { w, h, fx, tilt: Some(rot) }
    }

    /// The principal point (the image centre, SPEC §2).
    fn centre(&self) -> (f64, f64) {
        ((self.w as f64 - 1.0) / 2.0, (self.h as f64 - 1.0) / 2.0)
    }

    /// The ray through pixel `(x, y)`.
    pub(super) fn ray(&self, x: usize, y: usize) -> Ray {
        let (ppx, ppy) = self.centre();
        let (u, v) = ((x as f64 - ppx) / self.fx, (y as f64 - ppy) / self.fx);
        match self.tilt {
            None => Ray { a: u, b: v, to_camera: 1.0 },
            Some(r) => {
                let d = [
                    r[0][0] * u + r[0][1] * v + r[0][2],
                    r[1][0] * u + r[1][1] * v + r[1][2],
                    r[2][0] * u + r[2][1] * v + r[2][2],
                ];
                Ray { a: d[0] / d[2], b: d[1] / d[2], to_camera: 1.0 / d[2] }
            }
        }
    }

    /// The pixel an up-frame point `(x, y, z)` (z = world depth) projects to.
    pub(super) fn project(&self, p: [f64; 3]) -> (f64, f64) {
        let (ppx, ppy) = self.centre();
        let q = match self.tilt {
            None => p,
            // The inverse rotation is the transpose.
            Some(r) => [
                r[0][0] * p[0] + r[1][0] * p[1] + r[2][0] * p[2],
                r[0][1] * p[0] + r[1][1] * p[1] + r[2][1] * p[2],
                r[0][2] * p[0] + r[1][2] * p[1] + r[2][2] * p[2],
            ],
        };
        (ppx + self.fx * q[0] / q[2], ppy + self.fx * q[1] / q[2])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ray_projects_back_to_its_pixel() {
        let cam = Camera::tilted(640, 480, 500.0, 6f64.to_radians(), 0.7);
        for (x, y) in [(0, 0), (320, 240), (639, 13), (100, 479)] {
            let r = cam.ray(x, y);
            let z = 0.8;
            let (px, py) = cam.project([r.a * z, r.b * z, z]);
            assert!((px - x as f64).abs() < 1e-9 && (py - y as f64).abs() < 1e-9, "{x},{y} → {px},{py}");
        }
        // Straight down: the centre ray is the axis, and camera depth equals world depth.
        let r = Camera { tilt: None, ..cam }.ray(320, 240);
        assert!(r.a.abs() < 2e-3 && r.to_camera == 1.0);
        // Tilted, the floor below the camera is seen at a camera depth other than its height.
        assert!((cam.ray(320, 240).to_camera - 1.0).abs() > 1e-3);
    }
}
