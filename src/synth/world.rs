//! Domain randomisation: the worlds besides the classic look. A world family names the kind
//! of parts in the bin; everything else — the camera (height, focal length, depth unit,
//! tilt), the bin (size, wall height from none to 15 cm, slope, rim, place and turn in view),
//! the lighting and materials (dark to bright) and the depth sensor — is drawn afresh for
//! every scene of every family, so that a model trained across them cannot lean on one
//! renderer's look.

use std::f64::consts::PI;

use super::SynthParams;
use super::camera::Camera;
use super::layout::{
    Layout, Material, Piles, Placement, ToteLook, jitter_rgb, on_floor, painted, place_pieces, sample_family,
    sample_piles, sample_position, settle, steel,
};
use super::lean::lean;
use super::parts::{Cuboid, LinkDims, Posture, Shape, part_boxes};
use super::stereo::Stereo;
use super::tote::Bin;
use crate::rng::Xoshiro256;

/// A family of synthetic worlds: which parts fill the bin.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Family {
    /// The original look: one orange or red tote, chain links, one camera and sensor model.
    Classic,
    /// Chain links in randomised worlds.
    Links,
    /// Open rectangular frames of other sizes and proportions.
    Frames,
    /// Rods and bars: square bars and round rods lying on the floor.
    Rods,
    /// Cylinders lying on their side, and upright discs.
    Cylinders,
    /// Washers and rings lying flat.
    Rings,
    /// Thin fins standing upright, alone or on a base plate.
    Fins,
    /// L-brackets: a flat plate with a standing flange, or an L lying flat.
    Brackets,
    /// All of the above in one bin.
    Mixed,
    /// Heaps of irregular parts: each joins two to four boxes, lying cylinders and discs of
    /// random sizes at random turns, heaped and touching, many in finishes of their own.
    /// Rendered only when named: the mix keeps the nine families above, so that earlier
    /// seeds render the same scenes.
    Clutter,
    /// Blocks, bars, plates and open boxes, most of a size to grasp, heaped and leaning on one
    /// another at up to 45° as a physics engine leaves them (module `lean`): the one family
    /// with faces neither upright nor flat, besides lying cylinders. Rendered only when named,
    /// as [`Family::Clutter`] is.
    Leaning,
}

impl Family {
    /// Every family, in a fixed order: the mix's, then [`Family::Clutter`] and
    /// [`Family::Leaning`].
    pub const ALL: [Family; 11] = {
        let mut all = [Family::Clutter; 11];
        let mut i = 0;
        while i < Family::MIX.len() {
            all[i] = Family::MIX[i];
            i += 1;
        }
        all[10] = Family::Leaning;
        all
    };

    /// The families a mix draws from, in the order it draws.
    pub const MIX: [Family; 9] = [
        Family::Classic,
        Family::Links,
        Family::Frames,
        Family::Rods,
        Family::Cylinders,
        Family::Rings,
        Family::Fins,
        Family::Brackets,
        Family::Mixed,
    ];

    /// The family's name (lower case, as on the command line and in a scene's `.json`).
    pub fn name(self) -> &'static str {
        match self {
            Family::Classic => "classic",
            Family::Links => "links",
            Family::Frames => "frames",
            Family::Rods => "rods",
            Family::Cylinders => "cylinders",
            Family::Rings => "rings",
            Family::Fins => "fins",
            Family::Brackets => "brackets",
            Family::Mixed => "mixed",
            Family::Clutter => "clutter",
            Family::Leaning => "leaning",
        }
    }

    /// The family named `name`, if any.
    pub fn from_name(name: &str) -> Option<Family> {
        Family::ALL.into_iter().find(|f| f.name() == name)
    }
}

impl std::fmt::Display for Family {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A sampled world: camera, depth unit, the scene's layout and its depth sensor.
pub(super) struct World {
    /// The camera.
    pub(super) camera: Camera,
    /// Metres per depth unit.
    pub(super) depth_scale: f64,
    /// The tote and the parts.
    pub(super) layout: Layout,
    /// The depth sensor.
    pub(super) sensor: Stereo,
}

/// Samples a world of `family` (not [`Family::Classic`], which has its own sampler).
pub(super) fn sample_world(rng: &mut Xoshiro256, p: &SynthParams, family: Family) -> World {
    let (w, h) = (p.width as usize, p.height as usize);
    // The camera: 0.4–1.0 m above the floor, fx 380–650, a little tilt.
    let height = rng.range(0.4, 1.0);
    let fx = rng.range(380.0, 650.0) * p.width as f64 / 640.0;
    let depth_scale = if rng.chance(0.5) { 0.001 } else { 0.0001 };
    let tilt = rng.range(0.0, 6.0).to_radians();
    let camera = Camera::tilted(w, h, fx, tilt, rng.range(0.0, 2.0 * PI));
    let bin = sample_bin(rng, height, fx, w, h);
    let tote = sample_tote_look(rng, bin.flat);
    let sensor = Stereo::sample(rng);
    let protos: Vec<Proto> = (0..rng.int(1, 3)).map(|_| sample_proto(rng, family)).collect();
    let lot = lot_material(rng);
    // The same draws for every family, so that adding one changed no other's scenes; a heap
    // of clutter mixes finishes and touches far more.
    let clutter = family == Family::Clutter;
    let strays = rng.range(0.0, 0.4) + if clutter { 0.5 } else { 0.0 };
    let distractors = rng.range(0.0, 0.2);
    let touching = rng.range(0.0, 0.4) + if clutter { 0.5 } else { 0.0 };
    let n_parts = rng.int(p.parts.0, p.parts.1.max(p.parts.0));
    let piles = sample_piles(rng, &bin);
    // Parts may stand a little above a shallow tote's rim, never absurdly.
    let cap = (bin.rim_height - 0.005).max(0.08);

    let mut cuboids: Vec<Cuboid> = Vec::new();
    let mut materials = Vec::new();
    for _ in 0..n_parts {
        let proto = if rng.chance(distractors) { big_block(rng) } else { protos[rng.int(0, protos.len() - 1)] };
        // Clutter's parts are each their own shape, not a lot of one prototype.
        let proto = if clutter && !matches!(proto.kind, Kind::Block(..)) { sample_proto(rng, family) } else { proto };
        let proto = proto.varied(rng);
        let material = if rng.chance(strays) { world_material(rng) } else { lot };
        let part = materials.len();
        let near = (!cuboids.is_empty() && rng.chance(touching)).then(|| cuboids[rng.int(0, cuboids.len() - 1)]);
        if let Some(boxes) = place(rng, &bin, &piles, &cuboids, &proto, part, cap, near) {
            // A fifth of a leaning heap's parts lie level, as some do in any heap.
            let boxes = if family == Family::Leaning && rng.chance(0.8) {
                lean(rng, &bin, boxes, &cuboids, cap)
            } else {
                boxes
            };
            cuboids.extend(boxes);
        }
        materials.push(material);
    }
    let layout = Layout { bin, cuboids, materials, tote, texture_seed: rng.next_u64() };
    World { camera, depth_scale, layout, sensor }
}

/// The bin: floor size, walls from none (a flat table) to 15 cm, slope, rim, place and turn.
fn sample_bin(rng: &mut Xoshiro256, z_floor: f64, fx: f64, w: usize, h: usize) -> Bin {
    // Half the view at the floor, so that bins are sized and placed relative to what is seen.
    let (vx, vy) = (w as f64 / 2.0 * z_floor / fx, h as f64 / 2.0 * z_floor / fx);
    let flat = rng.chance(0.15);
    let xf = vx * rng.range(0.45, 1.3);
    let yf = (vy * rng.range(0.45, 1.3)).min(xf * 1.2);
    let rim_height = if flat { 0.0 } else { rng.range(0.03, 0.15) };
    let run = rng.range(0.002, 0.05);
    let yaw = if rng.chance(0.5) { rng.range(-8.0, 8.0) } else { rng.range(-45.0, 45.0) }.to_radians();
    Bin {
        z_floor,
        rim_height,
        ox: rng.range(-0.25, 0.25) * vx,
        oy: rng.range(-0.25, 0.25) * vy,
        c: yaw.cos(),
        s: yaw.sin(),
        xf,
        yf,
        xr: xf + run,
        yr: yf + run,
        rim_w: rng.range(0.003, 0.04),
        z_table: z_floor + rng.range(0.0, 0.05),
        flat,
    }
}

/// Tote colours seen in plants: blue, grey, black, green, orange, red, yellow.
const TOTE_COLOURS: [[f64; 3]; 7] = [
    [0.15, 0.3, 0.62],
    [0.45, 0.45, 0.47],
    [0.08, 0.08, 0.09],
    [0.2, 0.45, 0.25],
    [0.88, 0.42, 0.12],
    [0.72, 0.14, 0.11],
    [0.85, 0.7, 0.1],
];

/// The tote's and the table's appearance: any colour, IR albedo from dark to bright.
fn sample_tote_look(rng: &mut Xoshiro256, flat: bool) -> ToteLook {
    let base = TOTE_COLOURS[rng.int(0, TOTE_COLOURS.len() - 1)];
    let rgb = jitter_rgb(rng, base, 0.1);
    let luma = (rgb[0] + rgb[1] + rgb[2]) / 3.0;
    let floor = Material {
        ir: (0.15 + 0.9 * luma + rng.range(-0.15, 0.2)).clamp(0.06, 0.9),
        rgb,
        spec: rng.range(0.0, 0.15),
        texture: rng.range(0.03, 0.2),
    };
    let wall = Material { ir: floor.ir * rng.range(0.9, 1.05), rgb: rgb.map(|v| v * 0.95), ..floor };
    let rim = Material { ir: (floor.ir * 1.05).min(0.95), ..floor };
    let table_rgb = [[0.42, 0.42, 0.44], [0.55, 0.42, 0.28], [0.8, 0.8, 0.78], [0.2, 0.2, 0.22]][rng.int(0, 3)];
    let table = Material {
        ir: rng.range(0.2, 0.8),
        rgb: jitter_rgb(rng, table_rgb, 0.1),
        spec: rng.range(0.0, 0.1),
        texture: rng.range(0.05, 0.25),
    };
    // On a flat table the parts lie on the table itself.
    let floor = if flat { table } else { floor };
    ToteLook { floor, wall, rim, table }
}

/// A part's finish, from black rubber to white plastic: steel, painted, black, bright,
/// aluminium.
fn world_material(rng: &mut Xoshiro256) -> Material {
    match rng.unit() {
        r if r < 0.3 => steel(rng),
        r if r < 0.5 => painted(rng),
        r if r < 0.65 => {
            let g = rng.range(0.04, 0.12);
            Material { ir: rng.range(0.02, 0.08), rgb: [g, g, g * 1.05], spec: rng.range(0.0, 0.1), texture: 0.03 }
        }
        r if r < 0.85 => {
            let base = [[0.92, 0.92, 0.9], [0.95, 0.8, 0.2], [0.3, 0.6, 0.9], [0.9, 0.35, 0.2]][rng.int(0, 3)];
            Material {
                ir: rng.range(0.6, 0.95),
                rgb: jitter_rgb(rng, base, 0.06),
                spec: rng.range(0.05, 0.2),
                texture: 0.03,
            }
        }
        _ => {
            let g = rng.range(0.6, 0.8);
            Material { ir: rng.range(0.35, 0.6), rgb: [g, g, g * 1.02], spec: rng.range(0.3, 0.6), texture: 0.04 }
        }
    }
}

/// The lot's finish: most parts of a bin share it.
fn lot_material(rng: &mut Xoshiro256) -> Material {
    world_material(rng)
}

/// A part prototype: its solids in its own frame (x along its length), whether it stands
/// (and topples flat onto a pile), and what it is when toppled.
#[derive(Debug, Clone, Copy)]
struct Proto {
    kind: Kind,
}

/// The kinds of part, with their dimensions in metres.
// A compound is a few hundred bytes, copied a few dozen times a scene: not worth a box that
// would cost `Copy`.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy)]
enum Kind {
    /// A chain link or frame in a posture.
    Link(LinkDims, Posture),
    /// A square bar: length, width, height.
    Bar(f64, f64, f64),
    /// A round rod or cylinder lying on its side: length, radius.
    Cylinder(f64, f64),
    /// An upright ring or disc: outer radius, inner radius (0: a disc), height.
    Ring(f64, f64, f64),
    /// A standing fin: length, thickness, height, and its base plate (width, thickness) if any.
    Fin(f64, f64, f64, Option<(f64, f64)>),
    /// An L-bracket: a flat plate (length, width, thickness) with a flange of that height
    /// standing along one long edge.
    Bracket(f64, f64, f64, f64),
    /// An L lying flat: arm lengths, bar width, thickness.
    FlatL(f64, f64, f64, f64),
    /// A plain block: length, width, height.
    Block(f64, f64, f64),
    /// A box open at the top: length, width, height, wall thickness, and whether a post
    /// stands in its middle (a plastic brick lying upside down).
    Open(f64, f64, f64, f64, bool),
    /// An irregular part: its first `n` pieces joined.
    Compound(Compound),
}

/// Up to four solids joined into one part, each `(turn, (cx, cy, half_x, half_y, h0, h1),
/// shape)` in the part's frame: turned by `turn` radians about its own centre.
#[derive(Debug, Clone, Copy)]
struct Compound {
    n: usize,
    pieces: [(f64, [f64; 6], Shape); 4],
}

impl Compound {
    /// A random compound: a first box, lying cylinder or disc, and one to three more, each
    /// centred within the part so far (so that they join), some on top of the first.
    fn sample(rng: &mut Xoshiro256) -> Compound {
        let n = rng.int(2, 4);
        let mut pieces = [(0.0, [0.0; 6], Shape::Box); 4];
        let (mut ex, mut ey, mut top) = (0.0f64, 0.0f64, 0.0);
        for (k, piece) in pieces.iter_mut().enumerate().take(n) {
            let (hx, hy, hz) = (rng.range(0.004, 0.035), rng.range(0.003, 0.02), rng.range(0.004, 0.03));
            let (cx, cy) = if k == 0 { (0.0, 0.0) } else { (rng.range(-ex, ex), rng.range(-ey, ey)) };
            let turn = if k == 0 { 0.0 } else { rng.range(0.0, PI) };
            let h0 = if k > 0 && rng.chance(0.3) { top } else { 0.0 };
            let (dims, shape) = match rng.unit() {
                r if r < 0.6 => ([cx, cy, hx, hy, h0, h0 + hz], Shape::Box),
                r if r < 0.85 => {
                    let radius = hy.min(0.012);
                    ([cx, cy, hx, radius, h0, h0 + 2.0 * radius], Shape::Cylinder)
                }
                _ => {
                    let radius = hx.max(hy).min(0.02);
                    ([cx, cy, radius, radius, h0, h0 + hz], Shape::Ring { inner: 0.0 })
                }
            };
            if k == 0 {
                top = dims[5];
            }
            ex = ex.max(cx.abs() + dims[2]);
            ey = ey.max(cy.abs() + dims[3]);
            *piece = (turn, dims, shape);
        }
        Compound { n, pieces }
    }

    /// The compound scaled by `k` in every dimension.
    fn scaled(mut self, k: f64) -> Compound {
        for (_, dims, shape) in &mut self.pieces {
            *dims = dims.map(|v| v * k);
            if let Shape::Ring { inner } = shape {
                *inner *= k;
            }
        }
        self
    }
}

impl Proto {
    /// The prototype with every dimension varied by up to ±3 % (one lot is not identical).
    fn varied(self, rng: &mut Xoshiro256) -> Proto {
        let mut v = |x: f64| x * rng.range(0.97, 1.03);
        let kind = match self.kind {
            Kind::Link(d, p) => Kind::Link(
                LinkDims { length: v(d.length), width: v(d.width), bar: v(d.bar), thickness: v(d.thickness) },
                p,
            ),
            Kind::Bar(l, w, h) => Kind::Bar(v(l), v(w), v(h)),
            Kind::Cylinder(l, r) => Kind::Cylinder(v(l), v(r)),
            Kind::Ring(r, i, h) => Kind::Ring(v(r), v(i), v(h)),
            Kind::Fin(l, t, h, base) => Kind::Fin(v(l), v(t), v(h), base.map(|(bw, bt)| (v(bw), v(bt)))),
            Kind::Bracket(l, w, t, h) => Kind::Bracket(v(l), v(w), v(t), v(h)),
            Kind::FlatL(a, b, w, t) => Kind::FlatL(v(a), v(b), v(w), v(t)),
            Kind::Block(l, w, h) => Kind::Block(v(l), v(w), v(h)),
            Kind::Open(l, w, h, t, post) => Kind::Open(v(l), v(w), v(h), v(t), post),
            Kind::Compound(c) => Kind::Compound(c.scaled(v(1.0))),
        };
        Proto { kind }
    }

    /// Whether the part stands on an edge (and so only stands on the floor).
    fn stands(&self) -> bool {
        matches!(self.kind, Kind::Link(_, Posture::Side | Posture::End) | Kind::Fin(..) | Kind::Bracket(..))
    }

    /// The part lying flat, as it falls onto a pile.
    fn toppled(&self) -> Proto {
        let kind = match self.kind {
            Kind::Link(d, Posture::Side | Posture::End) => Kind::Link(d, Posture::Flat),
            Kind::Fin(l, t, h, None) => Kind::Block(l, h, t),
            Kind::Fin(l, _, _, Some((bw, bt))) => Kind::Block(l, bw, bt),
            Kind::Bracket(l, w, t, h) => Kind::Block(l, w + h, t),
            k => k,
        };
        Proto { kind }
    }

    /// The solids `(turn, (cx, cy, half_x, half_y, h0, h1), shape)` in the part's frame
    /// ([`place_pieces`]).
    fn pieces(&self) -> Vec<(f64, [f64; 6], Shape)> {
        let boxed = |v: Vec<[f64; 6]>| v.into_iter().map(|b| (0.0, b, Shape::Box)).collect();
        match self.kind {
            Kind::Link(d, posture) => boxed(part_boxes(posture, d, 0.0)),
            Kind::Bar(l, w, h) => boxed(vec![[0.0, 0.0, l / 2.0, w / 2.0, 0.0, h]]),
            Kind::Block(l, w, h) => boxed(vec![[0.0, 0.0, l / 2.0, w / 2.0, 0.0, h]]),
            Kind::Cylinder(l, r) => vec![(0.0, [0.0, 0.0, l / 2.0, r, 0.0, 2.0 * r], Shape::Cylinder)],
            Kind::Ring(r, inner, h) => vec![(0.0, [0.0, 0.0, r, r, 0.0, h], Shape::Ring { inner })],
            Kind::Fin(l, t, h, None) => boxed(vec![[0.0, 0.0, l / 2.0, t / 2.0, 0.0, h]]),
            Kind::Fin(l, t, h, Some((bw, bt))) => {
                boxed(vec![[0.0, 0.0, l / 2.0, bw / 2.0, 0.0, bt], [0.0, 0.0, l / 2.0, t / 2.0, bt, bt + h]])
            }
            Kind::Bracket(l, w, t, h) => {
                boxed(vec![[0.0, 0.0, l / 2.0, w / 2.0, 0.0, t], [0.0, w / 2.0 - t / 2.0, l / 2.0, t / 2.0, t, t + h]])
            }
            Kind::FlatL(a, b, w, t) => boxed(vec![
                [a / 2.0 - w / 2.0, 0.0, a / 2.0, w / 2.0, 0.0, t],
                [0.0, b / 2.0 - w / 2.0, w / 2.0, b / 2.0 - w / 2.0, 0.0, t],
            ]),
            Kind::Open(l, w, h, t, post) => {
                let (x, y) = (l / 2.0 - t / 2.0, w / 2.0 - t / 2.0);
                let mut v = vec![
                    [0.0, 0.0, l / 2.0, w / 2.0, 0.0, t],
                    [0.0, y, l / 2.0, t / 2.0, t, h],
                    [0.0, -y, l / 2.0, t / 2.0, t, h],
                    [x, 0.0, t / 2.0, w / 2.0 - t, t, h],
                    [-x, 0.0, t / 2.0, w / 2.0 - t, t, h],
                ];
                if post {
                    let r = (0.2 * w.min(l)).max(t);
                    v.push([0.0, 0.0, r, r, t, 0.9 * h]);
                }
                boxed(v)
            }
            Kind::Compound(c) => c.pieces[..c.n].to_vec(),
        }
    }
}

/// A block too large for the gripper: a distractor in every family.
fn big_block(rng: &mut Xoshiro256) -> Proto {
    Proto { kind: Kind::Block(rng.range(0.04, 0.12), rng.range(0.03, 0.08), rng.range(0.02, 0.07)) }
}

/// One prototype of `family`'s parts.
fn sample_proto(rng: &mut Xoshiro256, family: Family) -> Proto {
    let family = if family == Family::Mixed { Family::MIX[rng.int(1, 7)] } else { family };
    let kind = match family {
        Family::Classic | Family::Links | Family::Mixed => {
            let posture = match rng.unit() {
                r if r < 0.65 => Posture::Flat,
                r if r < 0.88 => Posture::Side,
                _ => Posture::End,
            };
            Kind::Link(sample_family(rng), posture)
        }
        Family::Frames => {
            let length = rng.range(0.04, 0.12);
            let width = rng.range(0.025, length.min(0.09));
            let bar = rng.range(0.003, 0.012).min(width / 3.0);
            let posture = if rng.chance(0.85) { Posture::Flat } else { Posture::Side };
            Kind::Link(LinkDims { length, width, bar, thickness: rng.range(0.004, 0.025) }, posture)
        }
        Family::Rods => {
            if rng.chance(0.5) {
                Kind::Bar(rng.range(0.04, 0.16), rng.range(0.004, 0.018), rng.range(0.004, 0.018))
            } else {
                Kind::Cylinder(rng.range(0.04, 0.16), rng.range(0.002, 0.009))
            }
        }
        // Radii skew small, so that some cylinders fit between the plates and many do not.
        Family::Cylinders => {
            if rng.chance(0.7) {
                Kind::Cylinder(rng.range(0.015, 0.12), 0.004 + 0.022 * rng.unit().powi(2))
            } else {
                Kind::Ring(0.004 + 0.02 * rng.unit().powi(2), 0.0, rng.range(0.008, 0.04))
            }
        }
        // From thin washers to bushings: a plate fits into the wider holes.
        Family::Rings => {
            let r = rng.range(0.008, 0.04);
            let wall = rng.range(0.002, 0.012).min(0.6 * r);
            Kind::Ring(r, r - wall, rng.range(0.002, 0.025))
        }
        Family::Fins => {
            let base = rng.chance(0.5).then(|| (rng.range(0.02, 0.05), rng.range(0.003, 0.01)));
            Kind::Fin(rng.range(0.02, 0.08), rng.range(0.0015, 0.006), rng.range(0.012, 0.05), base)
        }
        Family::Clutter => Kind::Compound(Compound::sample(rng)),
        // Sizes of wooden tower blocks, dominoes, plastic bricks and plates: most fit between
        // the plates one way or another.
        Family::Leaning => match rng.unit() {
            r if r < 0.35 => Kind::Block(rng.range(0.03, 0.09), rng.range(0.012, 0.03), rng.range(0.008, 0.02)),
            r if r < 0.55 => Kind::Block(rng.range(0.01, 0.035), rng.range(0.01, 0.035), rng.range(0.008, 0.03)),
            r if r < 0.7 => Kind::Bar(rng.range(0.04, 0.14), rng.range(0.005, 0.02), rng.range(0.005, 0.02)),
            r if r < 0.8 => Kind::Block(rng.range(0.03, 0.08), rng.range(0.02, 0.06), rng.range(0.003, 0.008)),
            _ => {
                let (l, w) = (rng.range(0.015, 0.06), rng.range(0.015, 0.035));
                Kind::Open(l, w, rng.range(0.008, 0.025), rng.range(0.0015, 0.004), rng.chance(0.5))
            }
        },
        Family::Brackets => {
            let t = rng.range(0.002, 0.008);
            if rng.chance(0.6) {
                Kind::Bracket(rng.range(0.02, 0.08), rng.range(0.015, 0.05), t, rng.range(0.012, 0.05))
            } else {
                Kind::FlatL(
                    rng.range(0.03, 0.09),
                    rng.range(0.03, 0.09),
                    rng.range(0.008, 0.025),
                    rng.range(0.003, 0.014),
                )
            }
        }
    };
    Proto { kind }
}

/// Drops a part into the bin: up to 30 tries at a random place (beside `near`, when given,
/// so that parts touch) and yaw where it lies wholly on the floor, rests on the highest solid
/// under it and stays below `cap`. Standing parts topple flat onto anything but the floor.
#[allow(clippy::too_many_arguments)]
fn place(
    rng: &mut Xoshiro256,
    bin: &Bin,
    piles: &Piles,
    placed: &[Cuboid],
    proto: &Proto,
    part: usize,
    cap: f64,
    near: Option<Cuboid>,
) -> Option<Vec<Cuboid>> {
    for _try in 0..30 {
        let (px, py) = match near {
            Some(o) => {
                // Beside another part: its centre in the bin frame, pushed out along a random
                // direction by about both parts' half sizes.
                let (lx, ly) = bin.local(o.x, o.y);
                let dir = rng.range(0.0, 2.0 * PI);
                let reach = o.hl.max(o.hw) + rng.range(0.005, 0.03);
                (lx + reach * dir.cos(), ly + reach * dir.sin())
            }
            None => sample_position(rng, bin, piles),
        };
        let yaw = rng.range(0.0, 2.0 * PI);
        let at = Placement { px, py, c: yaw.cos(), s: yaw.sin() };
        let boxes = place_pieces(bin, &proto.pieces(), at, part);
        if !on_floor(bin, &boxes) {
            continue;
        }
        let toppled = || place_pieces(bin, &proto.toppled().pieces(), at, part);
        if let Some(boxes) = settle(boxes, proto.stands(), toppled, placed, cap) {
            return Some(boxes);
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Parts and the solids they are made of, over a few clutter worlds.
    fn clutter_parts(seeds: std::ops::Range<u64>) -> Vec<Vec<Cuboid>> {
        let p = SynthParams { width: 320, height: 240, parts: (10, 16), ..SynthParams::default() };
        let mut parts = Vec::new();
        for seed in seeds {
            let world = sample_world(&mut Xoshiro256::new(seed), &p, Family::Clutter);
            let n = world.layout.materials.len();
            parts.extend((0..n).map(|k| world.layout.cuboids.iter().filter(|c| c.part == k).copied().collect()));
        }
        parts.into_iter().filter(|p: &Vec<Cuboid>| !p.is_empty()).collect()
    }

    #[test]
    fn clutter_parts_join_solids_at_their_own_turns_and_heap_up() {
        let parts = clutter_parts(0..6);
        assert!(parts.len() >= 30, "{} parts placed", parts.len());
        // Two to four solids a part (a distractor block is one), most turned against each other.
        assert!(parts.iter().all(|p| (1..=4).contains(&p.len())));
        let compound = parts.iter().filter(|p| p.len() >= 2).count();
        assert!(compound * 10 >= parts.len() * 7, "{compound} of {} parts compound", parts.len());
        let turned = parts
            .iter()
            .filter(|p| p.len() >= 2 && p.iter().any(|c| (c.c * p[0].s - c.s * p[0].c).abs() > 0.05))
            .count();
        assert!(turned * 10 >= compound * 8, "{turned} of {compound} compounds have turned pieces");
        // Solids of several shapes, and parts resting on others.
        let shapes: std::collections::BTreeSet<_> =
            parts.iter().flatten().map(|c| std::mem::discriminant(&c.shape)).map(|d| format!("{d:?}")).collect();
        assert_eq!(shapes.len(), 3, "boxes, lying cylinders and discs");
        let stacked = parts.iter().filter(|p| p.iter().map(|c| c.h0).fold(f64::MAX, f64::min) > 1e-9).count();
        assert!(stacked * 5 >= parts.len(), "{stacked} of {} parts rest on others", parts.len());
    }
}
