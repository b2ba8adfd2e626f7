//! Sampling a scene's layout: the tote, its materials, and the parts piled in it.

use std::f64::consts::PI;

use super::SynthParams;
use super::geom::quads_overlap;
use super::parts::{Cuboid, LinkDims, Posture, Shape, part_boxes};
use super::tote::{Bin, FLOOR, PART0, RIM, TABLE, WALL};
use crate::rng::Xoshiro256;

/// Surface appearance: IR albedo, RGB albedo, specular strength, texture strength.
#[derive(Debug, Clone, Copy)]
pub(super) struct Material {
    /// IR albedo.
    pub(super) ir: f64,
    /// RGB albedo.
    pub(super) rgb: [f64; 3],
    /// Specular strength.
    pub(super) spec: f64,
    /// Texture strength.
    pub(super) texture: f64,
}

/// The sampled scene before rendering.
pub(super) struct Layout {
    /// The tote's shape.
    pub(super) bin: Bin,
    /// The boxes of all placed parts.
    pub(super) cuboids: Vec<Cuboid>,
    /// Per part, placed or not (indexed by surface id − [`PART0`]).
    pub(super) materials: Vec<Material>,
    /// The tote's and the table's appearance.
    pub(super) tote: ToteLook,
    /// Seed of the texture noise.
    pub(super) texture_seed: u64,
}

impl Layout {
    /// The appearance of surface `surf` (a tote surface or `PART0 + part`).
    pub(super) fn material(&self, surf: u16) -> Material {
        match surf {
            FLOOR => self.tote.floor,
            WALL => self.tote.wall,
            RIM => self.tote.rim,
            TABLE => self.tote.table,
            p => self.materials[(p - PART0) as usize],
        }
    }
}

/// The appearance of the tote's surfaces and of the table.
#[derive(Debug, Clone, Copy)]
pub(super) struct ToteLook {
    pub(super) floor: Material,
    pub(super) wall: Material,
    pub(super) rim: Material,
    pub(super) table: Material,
}

/// The parts' finish: mostly one production lot; `style` decides whether all parts share
/// the lot's material or some are strays of another finish.
#[derive(Debug, Clone, Copy)]
struct Lot {
    style: f64,
    material: Material,
}

/// Where parts heap up: pile centres in the bin frame, their spread, and the share of
/// parts dropped on a pile rather than anywhere on the floor.
#[derive(Debug, Clone)]
pub(super) struct Piles {
    pub(super) centres: Vec<(f64, f64)>,
    pub(super) sigma: f64,
    pub(super) share: f64,
}

/// One part before placement.
#[derive(Debug, Clone, Copy)]
struct PartSpec {
    dims: LinkDims,
    posture: Posture,
    material: Material,
}

/// A part's position and yaw (cos/sin) in the bin frame.
#[derive(Debug, Clone, Copy)]
pub(super) struct Placement {
    pub(super) px: f64,
    pub(super) py: f64,
    pub(super) c: f64,
    pub(super) s: f64,
}

/// `base` scaled by a random brightness and per channel by a smaller random tint.
pub(super) fn jitter_rgb(rng: &mut Xoshiro256, base: [f64; 3], amount: f64) -> [f64; 3] {
    let k = 1.0 + rng.range(-amount, amount);
    base.map(|v| (v * k * (1.0 + rng.range(-amount, amount) * 0.5)).clamp(0.0, 1.0))
}

/// Samples a scene's layout. The draws happen in a fixed order (bin, tote look, link
/// families, lot, part count, piles, then each part), which is the seed's stream: reordering
/// any two steps would change every scene.
pub(super) fn sample_layout(rng: &mut Xoshiro256, p: &SynthParams) -> Layout {
    let bin = sample_bin(rng, p);
    let tote = sample_tote_look(rng);
    let families = sample_families(rng);
    let lot = sample_lot(rng);
    let n_parts = rng.int(p.parts.0, p.parts.1.max(p.parts.0));
    let piles = sample_piles(rng, &bin);

    let mut cuboids: Vec<Cuboid> = Vec::new();
    let mut materials = Vec::new();
    for _ in 0..n_parts {
        let spec = sample_part(rng, &families, &lot);
        let part = materials.len();
        if let Some(boxes) = place_part(rng, &bin, &piles, &cuboids, &spec, part) {
            cuboids.extend(boxes);
        }
        // A part that found no place still takes its id: ids seed the texture noise, so
        // skipping one would restyle every later part.
        materials.push(spec.material);
    }
    Layout { bin, cuboids, materials, tote, texture_seed: rng.next_u64() }
}

/// The tote: floor depth, rim height, yaw, offset, and the extents of floor and rim.
fn sample_bin(rng: &mut Xoshiro256, p: &SynthParams) -> Bin {
    let (w, h, fx) = (p.width as f64, p.height as f64, p.fx);
    let z_floor = rng.range(0.68, 0.74);
    let rim_height = rng.range(0.12, 0.16);
    let zr = z_floor - rim_height;
    let yaw: f64 = if rng.chance(0.6) { rng.range(-2.5, 2.5).to_radians() } else { 0.0 };
    let margin = rng.range(6.0, 28.0);
    let band = rng.range(30.0, 50.0);
    let ox = rng.range(-8.0, 8.0) * zr / fx;
    let oy = rng.range(-8.0, 8.0) * zr / fx;
    let xr = (w / 2.0 - margin) * zr / fx;
    let yr = (h / 2.0 - margin) * zr / fx;
    // Walls slope outward at least a little; at the image border perspective already
    // shows the wall over a band of fx·x·(1/z_rim − 1/z_floor) pixels.
    let xf = ((w / 2.0 - margin - band) * z_floor / fx).min(xr - 0.006).max(0.4 * xr);
    let yf = ((h / 2.0 - margin - band) * z_floor / fx).min(yr - 0.006).max(0.4 * yr);
    Bin {
        z_floor,
        rim_height,
        ox,
        oy,
        c: yaw.cos(),
        s: yaw.sin(),
        xf,
        yf,
        xr,
        yr,
        rim_w: rng.range(0.015, 0.035),
        z_table: z_floor + rng.range(0.005, 0.04),
        flat: false,
    }
}

/// The tote's colour and the table's.
fn sample_tote_look(rng: &mut Xoshiro256) -> ToteLook {
    // Tote colour: orange or red, like real ones.
    let tote = if rng.chance(0.6) { [0.88, 0.42, 0.12] } else { [0.72, 0.14, 0.11] };
    let tote = jitter_rgb(rng, tote, 0.08);
    let floor = Material { ir: rng.range(0.65, 0.8), rgb: tote, spec: 0.05, texture: 0.12 };
    let wall = Material { rgb: tote.map(|v| v * 0.95), texture: 0.08, ..floor };
    let rim = Material { ir: floor.ir * 1.05, rgb: tote.map(|v| (v * 1.05).min(1.0)), texture: 0.05, ..floor };
    let table_rgb = if rng.chance(0.5) { [0.42, 0.42, 0.44] } else { [0.55, 0.42, 0.28] };
    let table = Material { ir: rng.range(0.4, 0.6), rgb: jitter_rgb(rng, table_rgb, 0.1), spec: 0.0, texture: 0.2 };
    ToteLook { floor, wall, rim, table }
}

/// One or two families of identical links (a bin of one production lot).
fn sample_families(rng: &mut Xoshiro256) -> Vec<LinkDims> {
    (0..if rng.chance(0.3) { 2 } else { 1 }).map(|_| sample_family(rng)).collect()
}

/// The dimensions of one family of links.
pub(super) fn sample_family(rng: &mut Xoshiro256) -> LinkDims {
    // Bars skew thin and frames wide, within the ranges, so that many lie-flat links have
    // a hole a plate fits into (the ground truth decides which really do).
    let length = 0.030 + 0.030 * rng.unit().powf(0.35);
    let bar = 0.005 + 0.004 * rng.unit().powi(2);
    let wmin = (0.018f64).max(2.0 * bar + 0.012);
    let wmax = (0.035f64).min(length - 0.004).max(wmin);
    let width = wmin + (wmax - wmin) * rng.unit().powf(0.3);
    LinkDims { length, width, bar, thickness: rng.range(0.012, 0.025) }
}

/// Bare steel: grey, dark in IR, shiny.
pub(super) fn steel(rng: &mut Xoshiro256) -> Material {
    let g = rng.range(0.36, 0.55);
    Material {
        ir: rng.range(0.18, 0.32),
        rgb: [g * 0.96, g * 0.99, g * 1.04],
        spec: rng.range(0.25, 0.5),
        texture: 0.05,
    }
}

/// The colours parts are painted in.
const PALETTE: [[f64; 3]; 5] =
    [[0.12, 0.12, 0.13], [0.15, 0.3, 0.7], [0.9, 0.75, 0.15], [0.2, 0.55, 0.25], [0.85, 0.85, 0.82]];

/// Painted metal: a colour of [`PALETTE`], dark in IR, a little shiny.
pub(super) fn painted(rng: &mut Xoshiro256) -> Material {
    let base = PALETTE[rng.int(0, PALETTE.len() - 1)];
    Material { ir: rng.range(0.15, 0.3), rgb: jitter_rgb(rng, base, 0.06), spec: rng.range(0.08, 0.2), texture: 0.04 }
}

/// The lot's finish: steel or painted.
fn sample_lot(rng: &mut Xoshiro256) -> Lot {
    let style = rng.unit();
    let material = if style < 0.55 { steel(rng) } else { painted(rng) };
    Lot { style, material }
}

/// Where the piles are, how wide, and how many parts go onto them.
pub(super) fn sample_piles(rng: &mut Xoshiro256, bin: &Bin) -> Piles {
    let (xf, yf) = (bin.xf, bin.yf);
    let n_piles = rng.int(1, 3);
    let centres: Vec<(f64, f64)> = (0..n_piles)
        .map(|_| (rng.range(-0.7, 0.7) * (xf - 0.05).max(0.0), rng.range(-0.7, 0.7) * (yf - 0.05).max(0.0)))
        .collect();
    let sigma = rng.range(0.025, 0.05);
    // From scattered (easy) to heaped (hard) bins.
    let share = rng.range(0.3, 0.85);
    Piles { centres, sigma, share }
}

/// One part: a link of one of the families (varied by ±2 %) or a block, its posture and
/// its material.
fn sample_part(rng: &mut Xoshiro256, families: &[LinkDims], lot: &Lot) -> PartSpec {
    let dims = families[rng.int(0, families.len() - 1)];
    let vary = |rng: &mut Xoshiro256, v: f64| v * rng.range(0.98, 1.02);
    let mut dims = LinkDims {
        length: vary(rng, dims.length),
        width: vary(rng, dims.width),
        bar: vary(rng, dims.bar),
        thickness: vary(rng, dims.thickness),
    };
    let roll = rng.unit();
    let posture = match roll {
        r if r < 0.62 => Posture::Flat,
        r if r < 0.82 => Posture::Side,
        r if r < 0.89 => Posture::End,
        _ => Posture::Block,
    };
    if posture == Posture::Block {
        dims = LinkDims {
            length: rng.range(0.02, 0.05),
            width: rng.range(0.015, 0.04),
            bar: 0.0,
            thickness: rng.range(0.01, 0.03),
        };
    }
    let material = if lot.style < 0.8 {
        lot.material
    } else if rng.chance(0.5) {
        steel(rng)
    } else {
        painted(rng)
    };
    PartSpec { dims, posture, material }
}

/// Drops part `part` into the bin: up to 30 tries at a random place and yaw where it lies
/// wholly on the floor's footprint, rests on the highest box under it and stays below the
/// rim. Returns its boxes, or `None` if no try fits.
fn place_part(
    rng: &mut Xoshiro256,
    bin: &Bin,
    piles: &Piles,
    placed: &[Cuboid],
    spec: &PartSpec,
    part: usize,
) -> Option<Vec<Cuboid>> {
    for _try in 0..30 {
        let (px, py) = sample_position(rng, bin, piles);
        let yaw = rng.range(0.0, 2.0 * PI);
        let at = Placement { px, py, c: yaw.cos(), s: yaw.sin() };
        let boxes = place_boxes(bin, spec.posture, spec.dims, at, part);
        if !on_floor(bin, &boxes) {
            continue;
        }
        let stands = matches!(spec.posture, Posture::Side | Posture::End);
        let toppled = || place_boxes(bin, Posture::Flat, spec.dims, at, part);
        if let Some(boxes) = settle(boxes, stands, toppled, placed, bin.rim_height - 0.015) {
            return Some(boxes);
        }
    }
    None
}

/// Settles a part's `boxes`, dropped at one place, on the highest of the `placed` boxes under
/// it; a part that `stands` only stands on the floor, and on anything else lies as `toppled()`.
/// Returns the boxes lifted to rest there, or `None` if they would reach above `cap`.
pub(super) fn settle(
    boxes: Vec<Cuboid>,
    stands: bool,
    toppled: impl FnOnce() -> Vec<Cuboid>,
    placed: &[Cuboid],
    cap: f64,
) -> Option<Vec<Cuboid>> {
    let rest = resting_height(&boxes, placed);
    let (mut boxes, rest) = if rest > 0.0 && stands {
        let flat = toppled();
        let rest = resting_height(&flat, placed);
        (flat, rest)
    } else {
        (boxes, rest)
    };
    let top = boxes.iter().map(|b| b.h1).fold(0.0, f64::max);
    if rest + top > cap {
        return None;
    }
    for b in &mut boxes {
        b.h0 += rest;
        b.h1 += rest;
    }
    Some(boxes)
}

/// A part's centre in the bin frame: near a pile, or anywhere on the floor.
pub(super) fn sample_position(rng: &mut Xoshiro256, bin: &Bin, piles: &Piles) -> (f64, f64) {
    if rng.chance(piles.share) {
        let (cx, cy) = piles.centres[rng.int(0, piles.centres.len() - 1)];
        (cx + piles.sigma * rng.normal(), cy + piles.sigma * rng.normal())
    } else {
        (rng.range(-1.0, 1.0) * bin.xf, rng.range(-1.0, 1.0) * bin.yf)
    }
}

/// The camera-frame boxes of a part in `posture` at `at`, standing on the floor.
fn place_boxes(bin: &Bin, posture: Posture, dims: LinkDims, at: Placement, part: usize) -> Vec<Cuboid> {
    let pieces: Vec<_> = part_boxes(posture, dims, 0.0).into_iter().map(|b| (0.0, b, Shape::Box)).collect();
    place_pieces(bin, &pieces, at, part)
}

/// The camera-frame solids of a part made of `pieces` (each `(turn, (cx, cy, half_x, half_y,
/// h0, h1), shape)` in its own frame: turned by `turn` radians about its own centre) at `at`,
/// standing on the floor.
pub(super) fn place_pieces(bin: &Bin, pieces: &[(f64, [f64; 6], Shape)], at: Placement, part: usize) -> Vec<Cuboid> {
    let Placement { px, py, c, s } = at;
    pieces
        .iter()
        .map(|&(turn, [bx, by, hx, hy, h0, h1], shape)| {
            let (lx, ly) = (px + bx * c - by * s, py + bx * s + by * c);
            let (x, y) = bin.world(lx, ly);
            // The piece's own turn after the part's: a turn of 0 leaves (c, s) exactly as it is.
            let (pc, ps) = (c * turn.cos() - s * turn.sin(), s * turn.cos() + c * turn.sin());
            let (wc, ws) = (pc * bin.c - ps * bin.s, ps * bin.c + pc * bin.s);
            Cuboid { x, y, c: wc, s: ws, hl: hx, hw: hy, h0, h1, part, shape }
        })
        .collect()
}

/// Whether every corner of `boxes` lies on the floor, 2 mm clear of the walls.
pub(super) fn on_floor(bin: &Bin, boxes: &[Cuboid]) -> bool {
    boxes.iter().flat_map(|b| b.corners()).all(|[x, y]| {
        let (lx, ly) = bin.local(x, y);
        lx.abs() <= bin.xf - 0.002 && ly.abs() <= bin.yf - 0.002
    })
}

/// The height `boxes` rest at: the highest top among the placed boxes under their footprint
/// (0, the floor, if none).
pub(super) fn resting_height(boxes: &[Cuboid], placed: &[Cuboid]) -> f64 {
    boxes
        .iter()
        .flat_map(|b| {
            let q = b.corners();
            placed.iter().filter(move |o| quads_overlap(&q, &o.corners())).map(|o| o.h1)
        })
        .fold(0.0f64, f64::max)
}
