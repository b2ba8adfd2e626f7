//! Leaning parts: a part placed level tilted as a heap leaves it, one end on what lies under
//! it and the other lower, or propped on something small. Every other family's parts lie
//! level (their faces upright or flat); blocks dropped by a physics engine come to rest
//! leaning on one another, and their sloped faces are what [`super::Family::Leaning`] renders.

use super::geom::dot3;
use super::layout::on_floor;
use super::parts::{Cuboid, Shape};
use super::tote::Bin;
use crate::rng::Xoshiro256;

/// The steepest tilt about either axis, degrees.
const MAX_TILT_DEG: f64 = 45.0;

/// The height of the highest of `placed` whose footprint holds the point `(x, y)` (0, the
/// floor, where none does).
fn support(placed: &[Cuboid], x: f64, y: f64) -> f64 {
    placed
        .iter()
        .filter(|o| {
            let (dx, dy) = (x - o.x, y - o.y);
            (dx * o.c + dy * o.s).abs() <= o.hl && (-dx * o.s + dy * o.c).abs() <= o.hw
        })
        .map(|o| o.h1)
        .fold(0.0, f64::max)
}

/// The eight corners of a turned box in the up frame.
fn corners(cb: &Cuboid, half: [f64; 3], axes: [[f64; 3]; 3]) -> impl Iterator<Item = [f64; 3]> + '_ {
    let hc = 0.5 * (cb.h0 + cb.h1);
    (0..8).map(move |k| {
        let signs = [(k & 1) as f64 * 2.0 - 1.0, ((k >> 1) & 1) as f64 * 2.0 - 1.0, ((k >> 2) & 1) as f64 * 2.0 - 1.0];
        let mut p = [cb.x, cb.y, hc];
        for ((sg, h), e) in signs.into_iter().zip(half).zip(axes) {
            for (pi, ei) in p.iter_mut().zip(e) {
                *pi += sg * h * ei;
            }
        }
        p
    })
}

/// Tilts a part lying level (`boxes`, all [`Shape::Box`] at one yaw, resting where
/// `layout::settle` put them) about its width and its length axis: by the slope between the
/// supports under its two ends, plus a random lean (as if propped on something small), up to
/// 45°. It is then lowered or lifted until its lowest corner rests on what lies under it, none
/// below. Returns the turned solids ([`Shape::Oriented`]), or the level ones where the tilted
/// part would leave the floor or reach above `cap`.
pub(super) fn lean(rng: &mut Xoshiro256, bin: &Bin, boxes: Vec<Cuboid>, placed: &[Cuboid], cap: f64) -> Vec<Cuboid> {
    if boxes.is_empty() || boxes.iter().any(|b| b.shape != Shape::Box) {
        return boxes;
    }
    let (c, s) = (boxes[0].c, boxes[0].s);
    let n = boxes.len() as f64;
    let (x0, y0) = (boxes.iter().map(|b| b.x).sum::<f64>() / n, boxes.iter().map(|b| b.y).sum::<f64>() / n);
    let along = |b: &Cuboid| ((b.x - x0) * c + (b.y - y0) * s, -(b.x - x0) * s + (b.y - y0) * c);
    let reach_l = boxes.iter().map(|b| along(b).0.abs() + b.hl).fold(0.0, f64::max);
    let reach_w = boxes.iter().map(|b| along(b).1.abs() + b.hw).fold(0.0, f64::max);
    let bottom = boxes.iter().map(|b| b.h0).fold(f64::INFINITY, f64::min);
    let top = boxes.iter().map(|b| b.h1).fold(0.0, f64::max);
    let mid = 0.5 * (bottom + top);

    // The slope the supports under the ends give, then a random lean on top of it.
    let at = |u: f64, v: f64| support(placed, x0 + u * c - v * s, y0 + u * s + v * c);
    let slope = |lo: f64, hi: f64, span: f64| ((hi - lo) / span).atan();
    let max = MAX_TILT_DEG.to_radians();
    let propped = if rng.chance(0.5) { rng.range(-35.0, 35.0) } else { rng.range(-8.0, 8.0) };
    let pitch =
        (slope(at(-0.8 * reach_l, 0.0), at(0.8 * reach_l, 0.0), 1.6 * reach_l) + propped.to_radians()).clamp(-max, max);
    let rolled = if rng.chance(0.3) { rng.range(-30.0, 30.0) } else { rng.range(-6.0, 6.0) };
    let roll =
        (slope(at(0.0, -0.8 * reach_w), at(0.0, 0.8 * reach_w), 1.6 * reach_w) + rolled.to_radians()).clamp(-max, max);

    // The rotation in the part's frame (length, width, up): roll about the length axis, then
    // pitch about the width axis, so that +pitch lifts the +length end.
    let (cp, sp, cr, sr) = (pitch.cos(), pitch.sin(), roll.cos(), roll.sin());
    let rot = [[cp, -sp * sr, -sp * cr], [0.0, cr, -sr], [sp, cp * sr, cp * cr]];
    let apply = |d: [f64; 3]| rot.map(|r| dot3(r, d));
    // A vector of the part's frame in the up frame.
    let up_frame = |v: [f64; 3]| [v[0] * c - v[1] * s, v[0] * s + v[1] * c, v[2]];
    let axes = [0, 1, 2].map(|j| up_frame([rot[0][j], rot[1][j], rot[2][j]]));

    // Each box's half sizes along its own axes, which the turn keeps.
    let halves: Vec<[f64; 3]> = boxes.iter().map(|b| [b.hl, b.hw, 0.5 * (b.h1 - b.h0)]).collect();
    let mut turned: Vec<Cuboid> = boxes
        .iter()
        .zip(&halves)
        .map(|(b, &half)| {
            let (u, v) = along(b);
            let d = apply([u, v, 0.5 * (b.h0 + b.h1) - mid]);
            let ext = [0, 1, 2].map(|i| (0..3).map(|j| rot[i][j].abs() * half[j]).sum::<f64>());
            let centre = up_frame(d);
            Cuboid {
                x: x0 + centre[0],
                y: y0 + centre[1],
                hl: ext[0],
                hw: ext[1],
                h0: mid + d[2] - ext[2],
                h1: mid + d[2] + ext[2],
                shape: Shape::Oriented { half, axes },
                ..*b
            }
        })
        .collect();
    // Down (or up) until the lowest corner meets what lies under it.
    let lift = turned
        .iter()
        .zip(&halves)
        .flat_map(|(t, &half)| corners(t, half, axes).map(move |p| support(placed, p[0], p[1]) - p[2]))
        .fold(f64::NEG_INFINITY, f64::max);
    for b in &mut turned {
        b.h0 += lift;
        b.h1 += lift;
    }
    let high = turned.iter().map(|b| b.h1).fold(0.0, f64::max);
    if high > cap || !on_floor(bin, &turned) { boxes } else { turned }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_block_on_another_leans_down_to_the_floor_and_rests_on_a_corner() {
        let bin = Bin {
            z_floor: 0.7,
            rim_height: 0.15,
            ox: 0.0,
            oy: 0.0,
            c: 1.0,
            s: 0.0,
            xf: 0.2,
            yf: 0.15,
            xr: 0.21,
            yr: 0.16,
            rim_w: 0.02,
            z_table: 0.72,
            flat: false,
        };
        let under = Cuboid {
            x: 0.03,
            y: 0.0,
            c: 1.0,
            s: 0.0,
            hl: 0.02,
            hw: 0.02,
            h0: 0.0,
            h1: 0.02,
            part: 0,
            shape: Shape::Box,
        };
        // A jenga-like block placed level on top of it, its +x end over the other block.
        let level = Cuboid { x: 0.0, hl: 0.035, hw: 0.012, h0: 0.02, h1: 0.035, part: 1, ..under };
        let mut pitched = 0;
        for seed in 0..40 {
            let out = lean(&mut Xoshiro256::new(seed), &bin, vec![level], &[under], 0.2);
            let [b] = out[..] else { panic!("one solid") };
            let Shape::Oriented { half, axes } = b.shape else { continue };
            assert!(half.iter().zip([0.035, 0.012, 0.0075]).all(|(h, e)| (h - e).abs() < 1e-12), "{half:?}");
            let lowest =
                corners(&b, half, axes).map(|p| p[2] - support(&[under], p[0], p[1])).fold(f64::INFINITY, f64::min);
            assert!(lowest.abs() < 1e-9, "{seed}: the lowest corner rests, {lowest}");
            for e in axes {
                assert!((e.iter().map(|v| v * v).sum::<f64>() - 1.0).abs() < 1e-12);
            }
            // The length axis rises towards the support more often than not.
            if axes[0][2] > 0.1 {
                pitched += 1;
            }
        }
        assert!(pitched >= 25, "{pitched} of 40 lean up onto the block under them");
    }
}
