//! The noise-free raster: every pixel's ray cast against the tote and the parts (depth,
//! surface, normal), its depth in units, and the depth discontinuities.

use rayon::prelude::*;

use super::camera::Camera;
use super::layout::Layout;
use super::tote::{FLOOR, PART0};

/// The noise-free raster: depth in metres, surface id and up-frame normal per pixel.
pub(super) struct Raster {
    /// Width in pixels.
    pub(super) w: usize,
    /// Height in pixels.
    pub(super) h: usize,
    /// Camera depth in metres (what a depth image records), row-major.
    pub(super) z: Vec<f64>,
    /// Surface id ([`FLOOR`] … [`PART0`]` + k`).
    pub(super) surf: Vec<u16>,
    /// Unit normal of the surface seen, in the up frame.
    pub(super) normal: Vec<[f64; 3]>,
    /// Each pixel's ray slopes in the up frame: X = a·Z, Y = b·Z at world depth Z.
    pub(super) a: Vec<f64>,
    /// See `a`.
    pub(super) b: Vec<f64>,
}

impl Raster {
    /// The unit vector from the surface seen at pixel `i` back to the camera, in the up frame.
    pub(super) fn view(&self, i: usize) -> [f64; 3] {
        super::geom::norm3([-self.a[i], -self.b[i], 1.0])
    }
}

/// Casts every pixel's ray against the tote, then against the solids of the parts (each
/// only over its projected bounding rectangle), keeping the nearest hit.
pub(super) fn raycast(layout: &Layout, cam: &Camera) -> Raster {
    let (w, h) = (cam.w, cam.h);
    let rays: Vec<_> = (0..w * h).map(|i| cam.ray(i % w, i / w)).collect();
    let a: Vec<f64> = rays.iter().map(|r| r.a).collect();
    let b: Vec<f64> = rays.iter().map(|r| r.b).collect();
    // World depth while casting (the nearer hit along one ray is the smaller either way).
    let mut z = vec![0.0; w * h];
    let mut surf = vec![FLOOR; w * h];
    let mut normal = vec![[0.0, 0.0, 1.0]; w * h];
    z.par_chunks_mut(w).zip(surf.par_chunks_mut(w)).zip(normal.par_chunks_mut(w)).enumerate().for_each(
        |(y, ((zr, sr), nr))| {
            for x in 0..w {
                let i = y * w + x;
                (zr[x], sr[x], nr[x]) = layout.bin.cast(a[i], b[i]);
            }
        },
    );
    let zf = layout.bin.z_floor;
    for cb in &layout.cuboids {
        // Pixel bounds of the solid: project its eight corners.
        let (mut x0, mut y0, mut x1, mut y1) = (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
        for [cx, cy] in cb.corners() {
            for hh in [cb.h0, cb.h1] {
                let (px, py) = cam.project([cx, cy, zf - hh]);
                x0 = x0.min(px);
                x1 = x1.max(px);
                y0 = y0.min(py);
                y1 = y1.max(py);
            }
        }
        if !(x0.is_finite() && y0.is_finite() && x1.is_finite() && y1.is_finite()) || x1 < 0.0 || y1 < 0.0 {
            continue;
        }
        let xa = (x0.floor() - 1.0).max(0.0) as usize;
        let ya = (y0.floor() - 1.0).max(0.0) as usize;
        let xb = ((x1.ceil() + 1.0).max(0.0) as usize).min(w - 1);
        let yb = ((y1.ceil() + 1.0).max(0.0) as usize).min(h - 1);
        for y in ya..=yb {
            for x in xa..=xb {
                let i = y * w + x;
                if let Some((zz, n)) = cb.hit(a[i], b[i], zf)
                    && zz < z[i]
                {
                    z[i] = zz;
                    surf[i] = PART0 + cb.part as u16;
                    normal[i] = n;
                }
            }
        }
    }
    for (zi, r) in z.iter_mut().zip(&rays) {
        *zi *= r.to_camera;
    }
    Raster { w, h, z, surf, normal, a, b }
}

/// Metres to depth units, rounded; at least 1 so that the exact depth has a reading everywhere.
pub(super) fn to_units(z: f64, scale: f64) -> u16 {
    (z / scale).round().clamp(1.0, u16::MAX as f64) as u16
}

/// Whether a pixel sits at a depth discontinuity (an 8-neighbour differs by more than 5 mm).
pub(super) fn edge_map(r: &Raster) -> Vec<bool> {
    let (w, h) = (r.w, r.h);
    let mut out = vec![false; w * h];
    for y in 0..h {
        for x in 0..w {
            let z = r.z[y * w + x];
            let mut e = false;
            for (dx, dy) in [(-1i64, -1i64), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)] {
                let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                if nx >= 0
                    && ny >= 0
                    && (nx as usize) < w
                    && (ny as usize) < h
                    && (r.z[ny as usize * w + nx as usize] - z).abs() > 0.005
                {
                    e = true;
                    break;
                }
            }
            out[y * w + x] = e;
        }
    }
    out
}
