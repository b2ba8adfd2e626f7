//! Negative labels: rectangles of the trivial and challenging kinds (thesis 3.4) that
//! contain no graspable pixel, so every pose inside them is negative.

use std::f64::consts::PI;

use super::geom::{quads_overlap, rect_pixels};
use super::raster::Raster;
use super::tote::{FLOOR, PART0, RIM, TABLE, WALL};
use crate::geometry::RotatedRect;
use crate::ground_truth::GroundTruth;
use crate::labels::{self, Label, LabelClass};
use crate::rng::Xoshiro256;

/// Where negative labels are sampled (thesis 3.4: trivial and challenging cases).
#[derive(Debug, Clone, Copy, PartialEq)]
enum NegKind {
    Floor,
    Bin,
    PartTop,
    NearPositive,
    PartEdge,
}

/// Dilates a mask by a `(2r+1)²` square.
fn dilate(mask: &[bool], w: usize, h: usize, r: usize) -> Vec<bool> {
    let mut tmp = vec![false; w * h];
    for y in 0..h {
        for x in 0..w {
            let (a, b) = (x.saturating_sub(r), (x + r).min(w - 1));
            tmp[y * w + x] = mask[y * w + a..=y * w + b].iter().any(|&m| m);
        }
    }
    let mut out = vec![false; w * h];
    for y in 0..h {
        let (a, b) = (y.saturating_sub(r), (y + r).min(h - 1));
        for x in 0..w {
            out[y * w + x] = (a..=b).any(|yy| tmp[yy * w + x]);
        }
    }
    out
}

/// Up to `target` non-overlapping negative labels, the kinds taken in turn (the challenging
/// ones twice as often), each clear of the graspable mask dilated by 2 px.
pub(super) fn negative_labels(
    r: &Raster,
    gt: &GroundTruth,
    edges: &[bool],
    positives: &[Label],
    rng: &mut Xoshiro256,
    target: usize,
) -> Vec<Label> {
    let (w, h) = (r.w, r.h);
    let blocked = dilate(&gt.mask, w, h, 2);
    let near_part = dilate(&r.surf.iter().map(|&s| s >= PART0).collect::<Vec<_>>(), w, h, 3);
    let flat = |i: usize| !edges[i];
    let mut pools: Vec<(NegKind, Vec<usize>)> = vec![
        (NegKind::Floor, (0..w * h).filter(|&i| r.surf[i] == FLOOR && !near_part[i]).collect()),
        (NegKind::Bin, (0..w * h).filter(|&i| matches!(r.surf[i], WALL | RIM | TABLE)).collect()),
        (NegKind::PartTop, (0..w * h).filter(|&i| r.surf[i] >= PART0 && flat(i) && !blocked[i]).collect()),
        (NegKind::PartEdge, (0..w * h).filter(|&i| edges[i] && near_part[i] && !blocked[i]).collect()),
    ];
    if !positives.is_empty() {
        pools.push((NegKind::NearPositive, Vec::new()));
    }
    pools.retain(|(k, v)| *k == NegKind::NearPositive || !v.is_empty());
    // Challenging cases come up twice as often as trivial ones.
    let weight = |k: NegKind| match k {
        NegKind::Floor | NegKind::Bin => 1,
        NegKind::PartTop | NegKind::PartEdge | NegKind::NearPositive => 2,
    };
    let schedule: Vec<NegKind> = pools.iter().flat_map(|(k, _)| std::iter::repeat_n(*k, weight(*k))).collect();
    if schedule.is_empty() {
        return Vec::new();
    }
    let mut out: Vec<Label> = Vec::new();
    let mut slot = rng.int(0, schedule.len() - 1);
    let mut failures = 0;
    while out.len() < target && failures < 12 * target.max(1) {
        let kind = schedule[slot % schedule.len()];
        slot += 1;
        let mut placed = false;
        for _ in 0..40 {
            let (rw, rh) = (rng.range(15.0, 40.0), rng.range(15.0, 40.0));
            let angle = rng.range(0.0, PI);
            let (cx, cy) = if kind == NegKind::NearPositive {
                let l = &positives[rng.int(0, positives.len() - 1)];
                let c = l.rect.center();
                let dir = rng.range(0.0, 2.0 * PI);
                let (dx, dy) = (dir.cos(), dir.sin());
                // Half extents of both rectangles along the offset direction.
                let extent = |width: f64, height: f64, a: f64| {
                    (width / 2.0 * (a - dir).cos()).abs() + (height / 2.0 * (a - dir).sin()).abs()
                };
                let d = extent(l.rect.width(), l.rect.height(), l.rect.angle())
                    + extent(rw, rh, angle)
                    + rng.range(1.0, 6.0);
                (c[0] + d * dx, c[1] + d * dy)
            } else {
                let pool = &pools.iter().find(|(k, _)| *k == kind).expect("kind from pools").1;
                let i = pool[rng.int(0, pool.len() - 1)];
                ((i % w) as f64 + rng.range(-0.5, 0.5), (i / w) as f64 + rng.range(-0.5, 0.5))
            };
            let rect = RotatedRect::from_center(cx, cy, rw, rh, angle);
            let (x0, y0, x1, y1) = rect.bounds();
            if x0 < 0.5 || y0 < 0.5 || x1 > w as f64 - 1.5 || y1 > h as f64 - 1.5 {
                continue;
            }
            if out.iter().any(|o| quads_overlap(&o.rect.points, &rect.points)) {
                continue;
            }
            if rect_pixels(&rect, 0.75, w as u32, h as u32).iter().any(|&(x, y)| blocked[y as usize * w + x as usize]) {
                continue;
            }
            if let Ok(label) = labels::validate(LabelClass::Negative, rect.points, w as u32, h as u32) {
                out.push(label);
                placed = true;
                break;
            }
        }
        if !placed {
            failures += 1;
        }
    }
    out
}
