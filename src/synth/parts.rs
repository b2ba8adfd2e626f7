//! Part shapes: chain-link frames in their postures and plain blocks, each a set of upright
//! boxes, and the ray-box intersection that renders them.

/// An upright box: centre, yaw (cos/sin), half length along `e1`, half width along `e2`,
/// heights `h0..h1` above the floor, and the part it belongs to.
#[derive(Debug, Clone, Copy)]
pub(super) struct Cuboid {
    pub(super) x: f64,
    pub(super) y: f64,
    pub(super) c: f64,
    pub(super) s: f64,
    pub(super) hl: f64,
    pub(super) hw: f64,
    pub(super) h0: f64,
    pub(super) h1: f64,
    pub(super) part: usize,
}

impl Cuboid {
    /// The footprint's corners in camera-frame XY, in order around it.
    pub(super) fn corners(&self) -> [[f64; 2]; 4] {
        let (c, s) = (self.c, self.s);
        [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]].map(|[i, j]| {
            let (lx, ly) = (i * self.hl, j * self.hw);
            [self.x + lx * c - ly * s, self.y + lx * s + ly * c]
        })
    }

    /// Ray `(a·Z, b·Z, Z)` against the box: entry depth and up-frame normal of the face hit.
    pub(super) fn hit(&self, a: f64, b: f64, z_floor: f64) -> Option<(f64, [f64; 3])> {
        let mut lo = z_floor - self.h1;
        let mut hi = z_floor - self.h0;
        let mut normal = [0.0, 0.0, 1.0];
        // Along e1: s1(Z) = k·Z − m must lie in [−h, h].
        let slabs = [
            (a * self.c + b * self.s, self.x * self.c + self.y * self.s, self.hl, [self.c, self.s]),
            (-a * self.s + b * self.c, -self.x * self.s + self.y * self.c, self.hw, [-self.s, self.c]),
        ];
        for (k, m, h, e) in slabs {
            if k.abs() < 1e-12 {
                if m.abs() > h {
                    return None;
                }
                continue;
            }
            let (p, q) = ((m - h) / k, (m + h) / k);
            let (l, u) = if p < q { (p, q) } else { (q, p) };
            if l > lo {
                lo = l;
                let sg = -k.signum();
                normal = [sg * e[0], sg * e[1], 0.0];
            }
            hi = hi.min(u);
        }
        (lo <= hi).then_some((lo, normal))
    }
}

/// A chain link's outer length and width, bar width and plate thickness (metres).
#[derive(Debug, Clone, Copy)]
pub(super) struct LinkDims {
    pub(super) length: f64,
    pub(super) width: f64,
    pub(super) bar: f64,
    pub(super) thickness: f64,
}

/// How a part lies in the bin (the thesis's three postures of a link, Fig. 3.2, or a block).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Posture {
    /// Lying flat: a rectangular ring.
    Flat,
    /// Standing on a long side: a ridge `thickness` wide, `width` high.
    Side,
    /// Standing on an end: a ridge `thickness` wide, `length` high.
    End,
    /// A plain block.
    Block,
}

/// The boxes of one part in its own frame (x along its length), resting at height `rest`:
/// `(cx, cy, half_x, half_y, h0, h1)`.
pub(super) fn part_boxes(posture: Posture, d: LinkDims, rest: f64) -> Vec<[f64; 6]> {
    let (l, w, b, t) = (d.length, d.width, d.bar, d.thickness);
    match posture {
        Posture::Flat => vec![
            [0.0, w / 2.0 - b / 2.0, l / 2.0, b / 2.0, rest, rest + t],
            [0.0, -(w / 2.0 - b / 2.0), l / 2.0, b / 2.0, rest, rest + t],
            [l / 2.0 - b / 2.0, 0.0, b / 2.0, w / 2.0 - b, rest, rest + t],
            [-(l / 2.0 - b / 2.0), 0.0, b / 2.0, w / 2.0 - b, rest, rest + t],
        ],
        // A frame in the vertical plane: bottom and top bars, two posts.
        Posture::Side | Posture::End => {
            let (span, tall) = if posture == Posture::Side { (l, w) } else { (w, l) };
            vec![
                [0.0, 0.0, span / 2.0, t / 2.0, rest, rest + b],
                [0.0, 0.0, span / 2.0, t / 2.0, rest + tall - b, rest + tall],
                [span / 2.0 - b / 2.0, 0.0, b / 2.0, t / 2.0, rest + b, rest + tall - b],
                [-(span / 2.0 - b / 2.0), 0.0, b / 2.0, t / 2.0, rest + b, rest + tall - b],
            ]
        }
        // For blocks the dims mean: length × width footprint, thickness high.
        Posture::Block => vec![[0.0, 0.0, l / 2.0, w / 2.0, rest, rest + t]],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_hit_from_above() {
        let b = Cuboid { x: 0.0, y: 0.0, c: 1.0, s: 0.0, hl: 0.02, hw: 0.01, h0: 0.0, h1: 0.02, part: 0 };
        let (z, n) = b.hit(0.0, 0.0, 0.7).unwrap();
        assert!((z - 0.68).abs() < 1e-12 && n[2] == 1.0);
        assert!(b.hit(0.1, 0.0, 0.7).is_none());
        // A box off the axis shows the camera its near side: the ray reaching its edge
        // x = 0.1 at Z = 0.69 enters through that side, whose normal points back at −x.
        let side = Cuboid { x: 0.12, ..b };
        let (z, n) = side.hit(0.1 / 0.69, 0.0, 0.7).unwrap();
        assert!((z - 0.69).abs() < 1e-9 && n[0] < -0.99, "{z} {n:?}");
        // The same ray misses the box on the axis side of the camera.
        assert!(Cuboid { x: -0.12, ..b }.hit(0.1 / 0.69, 0.0, 0.7).is_none());
    }
}
