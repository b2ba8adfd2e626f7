//! The noise-free raster: every pixel's ray cast against the tote and the parts (depth,
//! surface, normal), its depth in units, and the depth discontinuities.

use rayon::prelude::*;

use super::SynthParams;
use super::layout::Layout;
use super::tote::{FLOOR, PART0};

/// The noise-free raster: depth in metres, surface id and up-frame normal per pixel.
pub(super) struct Raster {
    /// Width in pixels.
    pub(super) w: usize,
    /// Height in pixels.
    pub(super) h: usize,
    /// Depth in metres, row-major.
    pub(super) z: Vec<f64>,
    /// Surface id ([`FLOOR`] … [`PART0`]` + k`).
    pub(super) surf: Vec<u16>,
    /// Unit normal of the surface seen, in the up frame.
    pub(super) normal: Vec<[f64; 3]>,
    /// Ray slopes per column and row: X = a·Z, Y = b·Z.
    pub(super) a: Vec<f64>,
    pub(super) b: Vec<f64>,
}

/// Casts every pixel's ray against the tote, then against the boxes of the parts (each
/// only over its projected bounding rectangle), keeping the nearest hit.
pub(super) fn raycast(layout: &Layout, p: &SynthParams) -> Raster {
    let (w, h) = (p.width as usize, p.height as usize);
    let (ppx, ppy) = ((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0);
    let a: Vec<f64> = (0..w).map(|x| (x as f64 - ppx) / p.fx).collect();
    let b: Vec<f64> = (0..h).map(|y| (y as f64 - ppy) / p.fx).collect();
    let mut z = vec![0.0; w * h];
    let mut surf = vec![FLOOR; w * h];
    let mut normal = vec![[0.0, 0.0, 1.0]; w * h];
    z.par_chunks_mut(w).zip(surf.par_chunks_mut(w)).zip(normal.par_chunks_mut(w)).enumerate().for_each(
        |(y, ((zr, sr), nr))| {
            for (x, &ax) in a.iter().enumerate() {
                (zr[x], sr[x], nr[x]) = layout.bin.cast(ax, b[y]);
            }
        },
    );
    let zf = layout.bin.z_floor;
    for cb in &layout.cuboids {
        // Pixel bounds of the box: project its eight corners.
        let (mut x0, mut y0, mut x1, mut y1) = (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
        for [cx, cy] in cb.corners() {
            for hh in [cb.h0, cb.h1] {
                let zz = zf - hh;
                let (px, py) = (ppx + p.fx * cx / zz, ppy + p.fx * cy / zz);
                x0 = x0.min(px);
                x1 = x1.max(px);
                y0 = y0.min(py);
                y1 = y1.max(py);
            }
        }
        let xa = (x0.floor() - 1.0).max(0.0) as usize;
        let ya = (y0.floor() - 1.0).max(0.0) as usize;
        let xb = ((x1.ceil() + 1.0).max(0.0) as usize).min(w - 1);
        let yb = ((y1.ceil() + 1.0).max(0.0) as usize).min(h - 1);
        for (y, &by) in b.iter().enumerate().take(yb + 1).skip(ya) {
            for (x, &ax) in a.iter().enumerate().take(xb + 1).skip(xa) {
                let i = y * w + x;
                if let Some((zz, n)) = cb.hit(ax, by, zf)
                    && zz < z[i]
                {
                    z[i] = zz;
                    surf[i] = PART0 + cb.part as u16;
                    normal[i] = n;
                }
            }
        }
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
