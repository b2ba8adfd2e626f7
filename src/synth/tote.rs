//! The tote: its shape in the camera frame, the ray cast against it, and the ids of the
//! surfaces a pixel can see (the tote's, and one per part).

use super::geom::norm3;

/// Surface id of the tote's floor.
pub(super) const FLOOR: u16 = 0;
/// Surface id of the tote's sloped walls.
pub(super) const WALL: u16 = 1;
/// Surface id of the tote's flat rim.
pub(super) const RIM: u16 = 2;
/// Surface id of the table outside the tote.
pub(super) const TABLE: u16 = 3;
/// Surface id of part `k` is `PART0 + k`.
pub(super) const PART0: u16 = 4;

/// The tote: floor rectangle, sloped walls, flat rim of width `rim_w`, table outside.
#[derive(Debug, Clone, Copy)]
pub(super) struct Bin {
    /// Depth of the floor, metres.
    pub(super) z_floor: f64,
    /// Height of the rim above the floor.
    pub(super) rim_height: f64,
    /// Centre offset from the optical axis.
    pub(super) ox: f64,
    pub(super) oy: f64,
    /// cos/sin of the bin's yaw.
    pub(super) c: f64,
    pub(super) s: f64,
    /// Half extents of the floor and of the rim's inner edge, in the bin frame.
    pub(super) xf: f64,
    pub(super) yf: f64,
    pub(super) xr: f64,
    pub(super) yr: f64,
    /// Width of the flat rim.
    pub(super) rim_w: f64,
    /// Depth of the table outside the tote.
    pub(super) z_table: f64,
    /// No tote at all: the floor is a table filling the view.
    pub(super) flat: bool,
}

impl Bin {
    /// Depth of the rim.
    fn z_rim(&self) -> f64 {
        self.z_floor - self.rim_height
    }

    /// Camera-frame XY to bin frame.
    pub(super) fn local(&self, x: f64, y: f64) -> (f64, f64) {
        let (dx, dy) = (x - self.ox, y - self.oy);
        (dx * self.c + dy * self.s, -dx * self.s + dy * self.c)
    }

    /// Bin frame to camera-frame XY.
    pub(super) fn world(&self, lx: f64, ly: f64) -> (f64, f64) {
        (self.ox + lx * self.c - ly * self.s, self.oy + lx * self.s + ly * self.c)
    }

    /// Wall parameter: ≤ 0 on the floor, 1 at the rim's inner edge.
    fn wall_t(&self, lx: f64, ly: f64) -> (f64, bool) {
        let tx = (lx.abs() - self.xf) / (self.xr - self.xf);
        let ty = (ly.abs() - self.yf) / (self.yr - self.yf);
        if tx >= ty { (tx, true) } else { (ty, false) }
    }

    /// Casts the ray `(a·Z, b·Z, Z)`: depth, surface and up-frame normal.
    pub(super) fn cast(&self, a: f64, b: f64) -> (f64, u16, [f64; 3]) {
        if self.flat {
            return (self.z_floor, FLOOR, [0.0, 0.0, 1.0]);
        }
        let zr = self.z_rim();
        let (lx, ly) = self.local(a * zr, b * zr);
        let out = (lx.abs() - self.xr).max(ly.abs() - self.yr);
        if out > self.rim_w {
            return (self.z_table, TABLE, [0.0, 0.0, 1.0]);
        }
        if out > 0.0 {
            return (zr, RIM, [0.0, 0.0, 1.0]);
        }
        let zf = self.z_floor;
        let (lx, ly) = self.local(a * zf, b * zf);
        if self.wall_t(lx, ly).0 <= 0.0 {
            return (zf, FLOOR, [0.0, 0.0, 1.0]);
        }
        // The wall faces the camera, so g(Z) = Z − z_floor + h(Z) grows along the ray and
        // h = H·max(t_x, t_y): the hit is the smaller of the roots for t_x and t_y, each a
        // linear equation once the side (sign of the bin-frame coordinate) is fixed.
        let g = |z: f64| {
            let (lx, ly) = self.local(a * z, b * z);
            z - zf + self.rim_height * self.wall_t(lx, ly).0.clamp(0.0, 1.0)
        };
        let (lx0, ly0) = self.local(0.0, 0.0);
        let (lx1, ly1) = self.local(a, b);
        let (kx, ky) = (lx1 - lx0, ly1 - ly0); // l(Z) = l0 + k·Z
        let root = |l0: f64, k: f64, half: f64, run: f64| {
            let sg = (l0 + k * zf).signum();
            let q = self.rim_height / run;
            let den = 1.0 + q * sg * k;
            (den > 1e-9).then(|| (zf - q * (sg * l0 - half)) / den)
        };
        let candidates = [root(lx0, kx, self.xf, self.xr - self.xf), root(ly0, ky, self.yf, self.yr - self.yf)];
        let closed = candidates.into_iter().flatten().filter(|z| (zr..=zf).contains(z)).fold(f64::INFINITY, f64::min);
        let z = if closed.is_finite() && g(closed).abs() < 1e-9 {
            closed
        } else {
            let (mut lo, mut hi) = (zr, zf);
            for _ in 0..40 {
                let mid = 0.5 * (lo + hi);
                if g(mid) < 0.0 { lo = mid } else { hi = mid }
            }
            0.5 * (lo + hi)
        };
        let (lx, ly) = self.local(a * z, b * z);
        let (_, along_x) = self.wall_t(lx, ly);
        // Height rises outward: the normal tilts back toward the bin's centre.
        let (gx, gy) = if along_x {
            (lx.signum() * self.rim_height / (self.xr - self.xf), 0.0)
        } else {
            (0.0, ly.signum() * self.rim_height / (self.yr - self.yf))
        };
        let (wx, wy) = (gx * self.c - gy * self.s, gx * self.s + gy * self.c);
        let n = norm3([-wx, -wy, 1.0]);
        (z, WALL, n)
    }
}
