//! Part shapes: chain-link frames in their postures and plain blocks, each a set of upright
//! boxes, and the solids the world families add (cylinders lying on their side, upright
//! rings and discs, boxes tilted out of the upright), with the ray intersections that render
//! them.

/// What a [`Cuboid`]'s bounds hold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Shape {
    /// The box itself.
    Box,
    /// A cylinder lying along `e1`, radius `hw`, its axis halfway between `h0` and `h1`.
    Cylinder,
    /// An upright ring: outer radius `hl` (= `hw`), the given inner radius (0: a disc),
    /// from `h0` to `h1`.
    Ring {
        /// Inner radius in metres.
        inner: f64,
    },
    /// A box at any turn: half sizes along its own three axes, the axes as unit vectors in the
    /// up frame (camera-frame x, y and height above the floor), centred in the bounds (which
    /// then hold its extent, not its size).
    Oriented {
        /// Half sizes along `axes`, metres.
        half: [f64; 3],
        /// The box's axes in the up frame.
        axes: [[f64; 3]; 3],
    },
}

/// A solid in its bounding upright box: centre, yaw (cos/sin), half length along `e1`, half
/// width along `e2`, heights `h0..h1` above the floor, its shape, and the part it belongs to.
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
    pub(super) shape: Shape,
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

    /// Ray `(a·Z, b·Z, Z)` against the solid: entry depth and up-frame normal of the face hit.
    pub(super) fn hit(&self, a: f64, b: f64, z_floor: f64) -> Option<(f64, [f64; 3])> {
        match self.shape {
            Shape::Box => self.hit_box(a, b, z_floor),
            Shape::Cylinder => self.hit_cylinder(a, b, z_floor),
            Shape::Ring { inner } => self.hit_ring(a, b, z_floor, inner),
            Shape::Oriented { half, axes } => self.hit_oriented(a, b, z_floor, half, axes),
        }
    }

    /// The ray against the turned box: the intersection of its three slabs. Along an axis `A`
    /// the ray's offset from the centre, `(a·Z − x, b·Z − y, z_floor − Z − h_centre)·A`, is
    /// linear in `Z`; the face entered last is the one hit, its normal against the ray.
    fn hit_oriented(
        &self,
        a: f64,
        b: f64,
        z_floor: f64,
        half: [f64; 3],
        axes: [[f64; 3]; 3],
    ) -> Option<(f64, [f64; 3])> {
        let hc = 0.5 * (self.h0 + self.h1);
        let slabs = half
            .into_iter()
            .zip(axes)
            .map(|(h, e)| (e[0] * a + e[1] * b - e[2], e[0] * self.x + e[1] * self.y - e[2] * (z_floor - hc), h, e));
        let (lo, hi, normal) = clip_slabs(f64::NEG_INFINITY, f64::INFINITY, [0.0, 0.0, 1.0], slabs)?;
        (lo <= hi && lo > 0.0).then_some((lo, normal))
    }

    /// The ray against the lying cylinder: the slab of its length intersected with the
    /// depths where the ray is within the radius of the axis (a quadratic in `Z`).
    fn hit_cylinder(&self, a: f64, b: f64, z_floor: f64) -> Option<(f64, [f64; 3])> {
        let (c, s) = (self.c, self.s);
        // Along e1: the slab |k1·Z − m1| ≤ hl.
        let (k1, m1) = (a * c + b * s, self.x * c + self.y * s);
        let (mut lo, mut hi, mut end_cap) = (f64::NEG_INFINITY, f64::INFINITY, None);
        if k1.abs() < 1e-12 {
            if m1.abs() > self.hl {
                return None;
            }
        } else {
            let (p, q) = ((m1 - self.hl) / k1, (m1 + self.hl) / k1);
            (lo, hi) = if p < q { (p, q) } else { (q, p) };
            end_cap = Some([-k1.signum() * c, -k1.signum() * s, 0.0]);
        }
        // Across: v = k2·Z − m2 and height z_floor − Z around the axis at depth q.
        let (k2, m2) = (-a * s + b * c, -self.x * s + self.y * c);
        let r = self.hw;
        let q = z_floor - 0.5 * (self.h0 + self.h1);
        let (qa, qb, qc) = (k2 * k2 + 1.0, k2 * m2 + q, m2 * m2 + q * q - r * r);
        let disc = qb * qb - qa * qc;
        if disc < 0.0 {
            return None;
        }
        let (z1, z2) = ((qb - disc.sqrt()) / qa, (qb + disc.sqrt()) / qa);
        let z = lo.max(z1);
        if z > hi.min(z2) {
            return None;
        }
        let normal = if z1 >= lo || end_cap.is_none() {
            let v = k2 * z1 - m2;
            let up = q - z1;
            [v * -s / r, v * c / r, up / r]
        } else {
            end_cap.unwrap_or([0.0, 0.0, 1.0])
        };
        Some((z, normal))
    }

    /// The ray against the upright ring: its top face, its outer wall, or — through the hole —
    /// the inner wall on the far side.
    fn hit_ring(&self, a: f64, b: f64, z_floor: f64, inner: f64) -> Option<(f64, [f64; 3])> {
        let (top, bottom) = (z_floor - self.h1, z_floor - self.h0);
        // |P(Z)|² = A·Z² − 2·B·Z + C for the horizontal offset from the axis.
        let (qa, qb, qc) = (a * a + b * b, a * self.x + b * self.y, self.x * self.x + self.y * self.y);
        let within = |r: f64| -> Option<(f64, f64)> {
            if qa < 1e-18 {
                return (qc <= r * r).then_some((f64::NEG_INFINITY, f64::INFINITY));
            }
            let disc = qb * qb - qa * (qc - r * r);
            (disc >= 0.0).then(|| ((qb - disc.sqrt()) / qa, (qb + disc.sqrt()) / qa))
        };
        let radial = |z: f64, sign: f64| {
            let (px, py) = (a * z - self.x, b * z - self.y);
            let l = (px * px + py * py).sqrt().max(1e-12);
            [sign * px / l, sign * py / l, 0.0]
        };
        let (o1, o2) = within(self.hl)?;
        let (lo, hi) = (top.max(o1), bottom.min(o2));
        if lo > hi {
            return None;
        }
        let normal_at = |z: f64| if z <= top { [0.0, 0.0, 1.0] } else { radial(z, 1.0) };
        match within(inner).filter(|_| inner > 0.0) {
            Some((i1, i2)) if i1 <= lo && lo < i2 => (i2 <= hi).then(|| (i2, radial(i2, -1.0))),
            _ => Some((lo, normal_at(lo))),
        }
    }

    /// The ray against the box: the intersection of its height range and its two slabs.
    fn hit_box(&self, a: f64, b: f64, z_floor: f64) -> Option<(f64, [f64; 3])> {
        // Along e1: s1(Z) = k·Z − m must lie in [−h, h].
        let slabs = [
            (a * self.c + b * self.s, self.x * self.c + self.y * self.s, self.hl, [self.c, self.s, 0.0]),
            (-a * self.s + b * self.c, -self.x * self.s + self.y * self.c, self.hw, [-self.s, self.c, 0.0]),
        ];
        let (lo, hi, normal) = clip_slabs(z_floor - self.h1, z_floor - self.h0, [0.0, 0.0, 1.0], slabs)?;
        (lo <= hi).then_some((lo, normal))
    }
}

/// Narrows the depth interval `lo..hi` of a ray to each slab `(k, m, h, e)`, where the ray's
/// offset along the slab's axis `e` is `k·Z − m` and must lie in `[−h, h]`, keeping the normal
/// (`±e`, against the ray) of the face entered last. `None` where the ray runs parallel to a
/// slab outside it; the caller says whether what is left is a hit.
fn clip_slabs(
    mut lo: f64,
    mut hi: f64,
    mut normal: [f64; 3],
    slabs: impl IntoIterator<Item = (f64, f64, f64, [f64; 3])>,
) -> Option<(f64, f64, [f64; 3])> {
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
            normal = e.map(|v| sg * v);
        }
        hi = hi.min(u);
    }
    Some((lo, hi, normal))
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

    /// A 4 × 2 × 2 cm box on the floor at the origin, unturned.
    fn small_box() -> Cuboid {
        Cuboid { x: 0.0, y: 0.0, c: 1.0, s: 0.0, hl: 0.02, hw: 0.01, h0: 0.0, h1: 0.02, part: 0, shape: Shape::Box }
    }

    #[test]
    fn box_hit_from_above() {
        let b = small_box();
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

    #[test]
    fn an_oriented_box_hits_as_the_upright_box_when_unturned_and_slopes_when_tilted() {
        let b = Cuboid { x: 0.01, y: -0.02, c: 0.8, s: 0.6, ..small_box() };
        let axes = [[0.8, 0.6, 0.0], [-0.6, 0.8, 0.0], [0.0, 0.0, 1.0]];
        let turned = Cuboid { shape: Shape::Oriented { half: [0.02, 0.01, 0.01], axes }, ..b };
        for i in 0..41 {
            for j in 0..41 {
                let (a, bb) = ((i as f64 - 20.0) * 0.0015, (j as f64 - 20.0) * 0.0015);
                match (b.hit(a, bb, 0.7), turned.hit(a, bb, 0.7)) {
                    (None, None) => {}
                    (Some((z, n)), Some((zt, nt))) => {
                        assert!((z - zt).abs() < 1e-12, "{a} {bb}: {z} {zt}");
                        assert!(n.iter().zip(nt).all(|(u, v)| (u - v).abs() < 1e-12), "{n:?} {nt:?}");
                    }
                    (x, y) => panic!("{a} {bb}: {x:?} against {y:?}"),
                }
            }
        }
        // Tilted 20° about its width axis, its length axis rising along +x: the top face's height
        // climbs by tan 20° per unit along x near the centre, and its normal leans back to −x.
        let p = 20f64.to_radians();
        let axes = [[p.cos(), 0.0, p.sin()], [0.0, 1.0, 0.0], [-p.sin(), 0.0, p.cos()]];
        let tilted = Cuboid {
            x: 0.0,
            y: 0.0,
            c: 1.0,
            s: 0.0,
            shape: Shape::Oriented { half: [0.02, 0.01, 0.005], axes },
            h0: 0.02,
            h1: 0.04,
            ..b
        };
        let top = |x: f64| {
            let (z, n) = tilted.hit(x / 0.67, 0.0, 0.7).unwrap();
            assert!(n[0] < -0.3 && n[2] > 0.9, "{n:?}");
            0.7 - z
        };
        let slope = (top(0.005) - top(-0.005)) / 0.01;
        assert!((slope - p.tan()).abs() < 0.02, "slope {slope}");
        assert!(tilted.hit(0.03 / 0.67, 0.0, 0.7).is_none());
    }

    #[test]
    fn cylinder_and_ring_hits() {
        // A cylinder of radius 1 cm lying on the floor 0.7 m away, along x.
        let cyl = Cuboid {
            x: 0.0,
            y: 0.0,
            c: 1.0,
            s: 0.0,
            hl: 0.03,
            hw: 0.01,
            h0: 0.0,
            h1: 0.02,
            part: 0,
            shape: Shape::Cylinder,
        };
        let (z, n) = cyl.hit(0.0, 0.0, 0.7).unwrap();
        assert!((z - 0.68).abs() < 1e-12 && (n[2] - 1.0).abs() < 1e-9, "{z} {n:?}");
        // Half a radius off the axis the surface is lower and its normal leans outward.
        let (z, n) = cyl.hit(0.0, 0.005 / 0.68, 0.7).unwrap();
        assert!(z > 0.68 && z < 0.69 && n[1] > 0.3, "{z} {n:?}");
        assert!(cyl.hit(0.0, 0.012 / 0.69, 0.7).is_none());
        assert!(cyl.hit(0.04 / 0.69, 0.0, 0.7).is_none());
        // A ring of radius 2 cm with a 1 cm hole, 5 mm thick: its top, then the floor
        // through the hole (a miss), and a ray grazing through the hole onto the inner wall.
        let ring = Cuboid { hl: 0.02, hw: 0.02, h1: 0.005, shape: Shape::Ring { inner: 0.01 }, ..cyl };
        let (z, n) = ring.hit(0.015 / 0.695, 0.0, 0.7).unwrap();
        assert!((z - 0.695).abs() < 1e-12 && n[2] == 1.0);
        assert!(ring.hit(0.0, 0.0, 0.7).is_none());
        let (z, n) = ring.hit(0.00995 / 0.695, 0.0, 0.7).unwrap();
        assert!(z > 0.695 && z < 0.7 && n[0] < -0.99, "{z} {n:?}");
        assert!(ring.hit(0.03 / 0.69, 0.0, 0.7).is_none());
    }
}
