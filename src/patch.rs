//! Patches: size from depth, smart margins, the cropper, and the one crop-and-resize used by
//! both the dataset export and the server (SPEC §5, thesis Algorithms 3.2–3.4).
//!
//! [`Shot`] is what inference cuts patches from: the images of one camera shot, its focal
//! length and the gripper that sizes the patches.

use crate::geometry::RotatedRect;
use crate::gripper::Gripper;
use crate::imaging::{DepthImage, IrImage};
use crate::rng::Rng;

/// The network's input side in pixels (SPEC §6).
pub const INPUT_SIZE: usize = 224;

/// One input channel of a patch (SPEC §6): the model card lists them in the network's order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Channel {
    /// The IR image, normalised per patch.
    Ir,
    /// The depth image, normalised per patch, near = bright.
    Depth,
}

impl Channel {
    /// The channel of a card's name (`ir`, `depth`).
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "ir" => Some(Self::Ir),
            "depth" => Some(Self::Depth),
            _ => None,
        }
    }
}

/// How a patch's depth channel is scaled to [0, 255] (the model card's `depth_normalisation`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DepthNorm {
    /// SPEC §5: the patch's own min and max of valid readings to 0–255 (near bright). Heights
    /// are lost: a 5 mm step and a 60 mm one look alike, and a flat floor's noise fills the range.
    #[default]
    MinMax,
    /// Metric and relative: `128 + 127·(z_ref − z)/RELATIVE_SPAN_M`, clipped to 1–255, where
    /// `z_ref` is the median reading within 2 px of the crop centre. The same height above or
    /// below the centre gives the same value whatever the camera, its distance and its depth
    /// unit — what the exact ground truth (SPEC §3) depends on.
    Relative,
}

/// The depth span either side of the crop centre that [`DepthNorm::Relative`] maps to 1–255:
/// 40 mm, four times the gripper's ε (10 mm) and more than the tallest graspable part.
pub const RELATIVE_SPAN_M: f64 = 0.04;

impl DepthNorm {
    /// The name in a model card (`min-max`, `relative-40mm`).
    pub fn name(self) -> &'static str {
        match self {
            Self::MinMax => "min-max",
            Self::Relative => "relative-40mm",
        }
    }

    /// The normalisation a card names; a card without the field is SPEC §5's min-max.
    pub fn from_name(name: &str) -> Option<Self> {
        [Self::MinMax, Self::Relative].into_iter().find(|n| n.name() == name)
    }
}

/// Why a patch could not be cut.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PatchError {
    /// The network reads IR and the shot has none.
    #[error("this model reads IR: the ir image is required")]
    NoIr,
    /// No pixel of the depth image has a reading, so no patch can be sized.
    #[error("the depth image has no reading at all")]
    NoReading,
}

impl PatchError {
    /// The input at fault: `ir` or `depth`.
    pub fn field(&self) -> &'static str {
        match self {
            Self::NoIr => "ir",
            Self::NoReading => "depth",
        }
    }
}

/// The images and camera of one shot that inference cuts patches from (SPEC §5).
#[derive(Debug, Clone, Copy)]
pub struct Shot<'a> {
    /// The depth image.
    pub depth: &'a DepthImage,
    /// The IR image, required by models that read IR.
    pub ir: Option<&'a IrImage>,
    /// Focal length in pixels.
    pub fx: f64,
    /// The gripper whose stroke sizes the patches.
    pub gripper: Gripper,
}

impl Shot<'_> {
    /// The SPEC §5 crop for a patch around `(x, y)`: side `fx·2·stroke/z` from the depth there,
    /// slid inside the image by the cropper.
    pub fn crop_at(&self, x: f64, y: f64) -> Result<Crop, PatchError> {
        let z = center_depth(self.depth, x, y).ok_or(PatchError::NoReading)?;
        let side = patch_side(self.fx, self.gripper.stroke, z);
        Ok(Crop::inside(x, y, side, self.depth.width, self.depth.height))
    }

    /// The network input of `crop`: `channels` in order, `INPUT_SIZE`² values each, flat,
    /// depth min-max normalised (SPEC §5).
    pub fn patch(&self, crop: &Crop, channels: &[Channel]) -> Result<Vec<f32>, PatchError> {
        self.patch_as(crop, channels, DepthNorm::MinMax)
    }

    /// [`Shot::patch`] with the depth normalised as `norm`.
    pub fn patch_as(&self, crop: &Crop, channels: &[Channel], norm: DepthNorm) -> Result<Vec<f32>, PatchError> {
        let ir = if channels.contains(&Channel::Ir) { Some(self.ir.ok_or(PatchError::NoIr)?) } else { None };
        let cut = extract_as(self.depth, ir, crop, norm);
        // `extract` gives IR (when asked) then depth.
        let (ir_ch, depth_ch) = match cut.as_slice() {
            [ir, depth] => (Some(ir), depth),
            [depth] => (None, depth),
            _ => return Err(PatchError::NoReading),
        };
        let mut out = Vec::with_capacity(channels.len() * INPUT_SIZE * INPUT_SIZE);
        for c in channels {
            match c {
                Channel::Ir => out.extend_from_slice(ir_ch.ok_or(PatchError::NoIr)?),
                Channel::Depth => out.extend_from_slice(depth_ch),
            }
        }
        Ok(out)
    }
}

/// The depth at `(x, y)` for sizing a patch: the reading there, else the mean of the valid
/// readings in a 7×7 window, widened by 2 px until one is found (SPEC §5). `None` only for
/// an image without any reading.
pub fn center_depth(depth: &DepthImage, x: f64, y: f64) -> Option<f64> {
    let (w, h) = (depth.width as i64, depth.height as i64);
    let (xi, yi) = ((x.round() as i64).clamp(0, w - 1), (y.round() as i64).clamp(0, h - 1));
    if let Some(z) = depth.metres(xi as u32, yi as u32) {
        return Some(z);
    }
    let mut r = 3i64;
    loop {
        let (mut sum, mut n) = (0.0, 0usize);
        for yy in (yi - r).max(0)..=(yi + r).min(h - 1) {
            for xx in (xi - r).max(0)..=(xi + r).min(w - 1) {
                if let Some(z) = depth.metres(xx as u32, yy as u32) {
                    sum += z;
                    n += 1;
                }
            }
        }
        if n > 0 {
            return Some(sum / n as f64);
        }
        if r > w.max(h) {
            return None;
        }
        r += 2;
    }
}

/// The patch side in image pixels, `wp = fx·2·stroke/z` (SPEC §5).
pub fn patch_side(fx: f64, stroke: f64, z: f64) -> f64 {
    fx * 2.0 * stroke / z
}

/// How far a crop centre may slide from the label's centre in each direction while the label
/// keeps at least the safe margin from every side (thesis Algorithm 3.2), in image pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Margins {
    /// Towards −x.
    pub left: f64,
    /// Towards +x.
    pub right: f64,
    /// Towards −y.
    pub up: f64,
    /// Towards +y.
    pub down: f64,
}

/// Smart margins of `rect` in a `side`×`side` patch centred on it with safe margin `m`. A
/// label too large to keep its margin gets zero slide on that axis.
pub fn smart_margins(rect: &RotatedRect, side: f64, m: f64) -> Margins {
    let (x0, y0, x1, y1) = rect.bounds();
    let [cx, cy] = rect.center();
    let half = side / 2.0;
    // The crop centre c keeps the label inside with margin m iff x1 − half + m ≤ c ≤ x0 + half − m.
    let axis = |lo: f64, hi: f64, c: f64| {
        let (cmin, cmax) = (hi - half + m, lo + half - m);
        if cmin > cmax { (0.0, 0.0) } else { ((c - cmin).max(0.0), (cmax - c).max(0.0)) }
    };
    let (left, right) = axis(x0, x1, cx);
    let (up, down) = axis(y0, y1, cy);
    Margins { left, right, up, down }
}

/// The safe margin for a label (SPEC §5): 10 % of the label's size for positives, 0 for negatives.
pub fn safe_margin(rect: &RotatedRect, positive: bool) -> f64 {
    if positive { 0.1 * rect.width().max(rect.height()) } else { 0.0 }
}

/// A square crop of the image: centre and side in image pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Crop {
    /// Centre x.
    pub cx: f64,
    /// Centre y.
    pub cy: f64,
    /// Side.
    pub side: f64,
}

impl Crop {
    /// The cropper (thesis Algorithm 3.3, with the y typo fixed): slides a crop that overflows
    /// the image back inside and returns it with its actual centre. A crop larger than the
    /// image is centred on it.
    pub fn inside(cx: f64, cy: f64, side: f64, width: u32, height: u32) -> Crop {
        let fit = |c: f64, extent: f64| {
            let (lo, hi) = (side / 2.0, extent - side / 2.0);
            if lo > hi { extent / 2.0 } else { c.clamp(lo, hi) }
        };
        // The image spans [−0.5, W−0.5] around pixel centres; a crop may use all of it.
        Crop { cx: fit(cx + 0.5, width as f64) - 0.5, cy: fit(cy + 0.5, height as f64) - 0.5, side }
    }

    /// Pixels of the network input per image pixel.
    pub fn scale(&self) -> f64 {
        INPUT_SIZE as f64 / self.side
    }

    /// Image coordinates → patch coordinates (pixel centres at integers in both).
    pub fn to_patch(&self, x: f64, y: f64) -> (f64, f64) {
        let k = self.scale();
        let half = (INPUT_SIZE as f64 - 1.0) / 2.0;
        ((x - self.cx) * k + half, (y - self.cy) * k + half)
    }

    /// Patch coordinates → image coordinates.
    pub fn to_image(&self, u: f64, v: f64) -> (f64, f64) {
        let k = self.scale();
        let half = (INPUT_SIZE as f64 - 1.0) / 2.0;
        ((u - half) / k + self.cx, (v - half) / k + self.cy)
    }

    /// A rectangle in patch coordinates.
    pub fn rect_to_patch(&self, r: &RotatedRect) -> RotatedRect {
        RotatedRect {
            points: r.points.map(|[x, y]| {
                let (u, v) = self.to_patch(x, y);
                [u, v]
            }),
        }
    }
}

/// A random crop for a label (thesis Algorithm 3.4): the centre sampled inside the smart
/// margins, then the cropper.
pub fn random_crop(rect: &RotatedRect, side: f64, positive: bool, width: u32, height: u32, rng: &mut Rng) -> Crop {
    let m = smart_margins(rect, side, safe_margin(rect, positive));
    let [cx, cy] = rect.center();
    let x = rng.range(cx - m.left, cx + m.right);
    let y = rng.range(cy - m.up, cy + m.down);
    Crop::inside(x, y, side, width, height)
}

/// Where one output pixel samples along one axis: the two source indices and the weight of the
/// second, clamped at the borders exactly as a bilinear sample at that coordinate is.
#[derive(Clone, Copy)]
struct Tap {
    i0: usize,
    i1: usize,
    f: f32,
}

fn tap(c: f64, n: usize) -> Tap {
    let c = c.clamp(0.0, (n - 1) as f64);
    let i0 = c.floor() as usize;
    Tap { i0, i1: (i0 + 1).min(n - 1), f: (c - i0 as f64) as f32 }
}

/// The image window a crop covers, in whole pixels, clamped to the image.
fn window(crop: &Crop, w: u32, h: u32) -> (usize, usize, usize, usize) {
    let half = crop.side / 2.0;
    let x0 = (crop.cx - half).floor().max(0.0) as usize;
    let y0 = (crop.cy - half).floor().max(0.0) as usize;
    let x1 = ((crop.cx + half).ceil() as usize).min(w as usize - 1);
    let y1 = ((crop.cy + half).ceil() as usize).min(h as usize - 1);
    (x0, y0, x1, y1)
}

/// Normalises a window to [0, 255] by its own min and max (SPEC §1, per patch): `near_high`
/// inverts, so that for depth near is bright; `None` values (no reading) become 0.
fn normalise(values: &[Option<f32>], near_high: bool) -> Vec<f32> {
    let (lo, hi) =
        values.iter().flatten().fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &v| (lo.min(v), hi.max(v)));
    let span = if hi > lo { hi - lo } else { 1.0 };
    values
        .iter()
        .map(|v| match v {
            None => 0.0,
            Some(v) if near_high => 255.0 * (hi - v) / span,
            Some(v) => 255.0 * (v - lo) / span,
        })
        .collect()
}

/// Crops one channel and resizes it bilinearly to `INPUT_SIZE`², values in [0, 255] rounded to
/// whole numbers (what the dataset stores as `u8`, so serving sees exactly what training saw).
/// `at(x, y)` reads a pixel; only the crop's window is read.
fn resample(
    at: impl Fn(usize, usize) -> Option<f32>,
    w: u32,
    h: u32,
    crop: &Crop,
    normalise: impl Fn(&[Option<f32>]) -> Vec<f32>,
) -> Vec<f32> {
    let (x0, y0, x1, y1) = window(crop, w, h);
    let (ww, wh) = (x1 - x0 + 1, y1 - y0 + 1);
    let mut win = Vec::with_capacity(ww * wh);
    for y in y0..=y1 {
        win.extend((x0..=x1).map(|x| at(x, y)));
    }
    let norm = normalise(&win);
    // The sample position of output (u, v) is separable: x depends on u only, y on v only.
    let xs: Vec<Tap> = (0..INPUT_SIZE).map(|u| tap(crop.to_image(u as f64, 0.0).0 - x0 as f64, ww)).collect();
    let ys: Vec<Tap> = (0..INPUT_SIZE).map(|v| tap(crop.to_image(0.0, v as f64).1 - y0 as f64, wh)).collect();
    // Horizontal pass once per source row the vertical taps read (a source row feeds several
    // output rows when a patch is enlarged), then the vertical pass over whole rows. The same
    // products in the same order as the direct formula (`direct` in the tests), so the values
    // are bit for bit those of one bilinear sample per output pixel.
    let (first, last) = match (ys.first(), ys.last()) {
        (Some(a), Some(b)) => (a.i0, b.i1),
        _ => return Vec::new(),
    };
    let mut rows = vec![0.0f32; (last - first + 1) * INPUT_SIZE];
    for (r, row) in rows.chunks_exact_mut(INPUT_SIZE).enumerate() {
        let src = &norm[(first + r) * ww..(first + r + 1) * ww];
        for (o, tx) in row.iter_mut().zip(&xs) {
            *o = src[tx.i0] * (1.0 - tx.f) + src[tx.i1] * tx.f;
        }
    }
    let mut out = Vec::with_capacity(INPUT_SIZE * INPUT_SIZE);
    for ty in &ys {
        let top = &rows[(ty.i0 - first) * INPUT_SIZE..(ty.i0 - first + 1) * INPUT_SIZE];
        let bottom = &rows[(ty.i1 - first) * INPUT_SIZE..(ty.i1 - first + 1) * INPUT_SIZE];
        let (a, b) = (1.0 - ty.f, ty.f);
        // Round half up by truncation: the same as `round()` for these non-negative values, and
        // it vectorises.
        out.extend(top.iter().zip(bottom).map(|(&t, &u)| ((t * a + u * b + 0.5) as i32).clamp(0, 255) as f32));
    }
    out
}

/// The network's channels for one crop, each `INPUT_SIZE`² values in [0, 255], row-major:
/// IR first (when given), then depth — normalised per patch, depth near = bright, no reading = 0.
pub fn extract(depth: &DepthImage, ir: Option<&IrImage>, crop: &Crop) -> Vec<Vec<f32>> {
    extract_as(depth, ir, crop, DepthNorm::MinMax)
}

/// [`extract`] with the depth normalised as `norm` (IR is always min-max).
pub fn extract_as(depth: &DepthImage, ir: Option<&IrImage>, crop: &Crop, norm: DepthNorm) -> Vec<Vec<f32>> {
    let mut channels = Vec::with_capacity(2);
    if let Some(ir) = ir {
        let w = ir.width as usize;
        let at = |x: usize, y: usize| Some(ir.data[y * w + x] as f32);
        channels.push(resample(at, ir.width, ir.height, crop, |v| normalise(v, false)));
    }
    let w = depth.width as usize;
    let at = |x: usize, y: usize| {
        let u = depth.units[y * w + x];
        (u != 0).then_some(u as f32)
    };
    let cut = match norm {
        DepthNorm::MinMax => resample(at, depth.width, depth.height, crop, |v| normalise(v, true)),
        DepthNorm::Relative => {
            // Depth units per 127 levels; `None` (no reading at all) leaves every value a hole.
            let span = (RELATIVE_SPAN_M / depth.scale) as f32;
            let reference = reference_units(depth, crop.cx, crop.cy);
            let relative = |v: &[Option<f32>]| -> Vec<f32> {
                v.iter()
                    .map(|u| match (u, reference) {
                        (Some(u), Some(r)) => (128.0 + 127.0 * (r - u) / span).clamp(1.0, 255.0),
                        _ => 0.0,
                    })
                    .collect()
            };
            resample(at, depth.width, depth.height, crop, relative)
        }
    };
    channels.push(cut);
    channels
}

/// The median reading (in units) within 2 px of `(x, y)`, the window widened by 2 px until it
/// holds one: robust to the flying pixels and holes a crop centre may sit on.
fn reference_units(depth: &DepthImage, x: f64, y: f64) -> Option<f32> {
    let (w, h) = (depth.width as i64, depth.height as i64);
    let (xi, yi) = ((x.round() as i64).clamp(0, w - 1), (y.round() as i64).clamp(0, h - 1));
    let mut r = 2i64;
    loop {
        let mut vals: Vec<u16> = Vec::new();
        for yy in (yi - r).max(0)..=(yi + r).min(h - 1) {
            for xx in (xi - r).max(0)..=(xi + r).min(w - 1) {
                let u = depth.units[(yy * w + xx) as usize];
                if u != 0 {
                    vals.push(u);
                }
            }
        }
        if !vals.is_empty() {
            let mid = vals.len() / 2;
            return Some(*vals.select_nth_unstable(mid).1 as f32);
        }
        if r > w.max(h) {
            return None;
        }
        r += 2;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn margins_keep_the_label_inside_with_its_margin() {
        let mut rng = Rng::new(7);
        for _ in 0..500 {
            let r = RotatedRect::from_center(
                rng.range(60.0, 580.0),
                rng.range(60.0, 420.0),
                rng.range(4.0, 30.0),
                rng.range(4.0, 30.0),
                rng.range(0.0, 3.2),
            );
            let side = rng.range(40.0, 120.0);
            let positive = rng.unit() < 0.5;
            let m = safe_margin(&r, positive);
            let mg = smart_margins(&r, side, m);
            let [cx, cy] = r.center();
            let (x0, y0, x1, y1) = r.bounds();
            // Every allowed centre keeps the label at least m from every side.
            for (dx, dy) in [(-mg.left, -mg.up), (mg.right, mg.down), (-mg.left, mg.down), (mg.right, -mg.up)] {
                let (px, py) = (cx + dx, cy + dy);
                let h = side / 2.0;
                if mg.left + mg.right > 0.0 {
                    assert!(x0 - (px - h) >= m - 1e-9 && (px + h) - x1 >= m - 1e-9);
                }
                if mg.up + mg.down > 0.0 {
                    assert!(y0 - (py - h) >= m - 1e-9 && (py + h) - y1 >= m - 1e-9);
                }
            }
        }
    }

    #[test]
    fn cropper_never_leaves_the_image() {
        let mut rng = Rng::new(3);
        for _ in 0..2000 {
            let side = rng.range(10.0, 700.0);
            let c = Crop::inside(rng.range(-100.0, 800.0), rng.range(-100.0, 600.0), side, 640, 480);
            if side <= 480.0 {
                assert!(c.cx - side / 2.0 >= -0.5 - 1e-9 && c.cx + side / 2.0 <= 639.5 + 1e-9, "{c:?}");
                assert!(c.cy - side / 2.0 >= -0.5 - 1e-9 && c.cy + side / 2.0 <= 479.5 + 1e-9, "{c:?}");
            }
            let (u, v) = c.to_patch(c.cx, c.cy);
            assert!((u - 111.5).abs() < 1e-9 && (v - 111.5).abs() < 1e-9);
            let (x, y) = c.to_image(17.0, 200.0);
            let (u, v) = c.to_patch(x, y);
            assert!((u - 17.0).abs() < 1e-9 && (v - 200.0).abs() < 1e-9);
        }
    }

    #[test]
    fn extract_normalises_and_keeps_geometry() {
        // A bright spot in IR and a near block in depth at (100, 80).
        let (w, h) = (200u32, 160u32);
        let mut units = vec![700u16; (w * h) as usize];
        let mut ir = vec![10u16; (w * h) as usize];
        for y in 75..86 {
            for x in 95..106 {
                units[(y * w + x) as usize] = 650;
                ir[(y * w + x) as usize] = 200;
            }
        }
        let depth = DepthImage::new(w, h, units, 0.001);
        let ir = IrImage { width: w, height: h, data: ir, bits: 8 };
        let crop = Crop::inside(100.0, 80.0, 56.0, w, h);
        let ch = extract(&depth, Some(&ir), &crop);
        assert_eq!(ch.len(), 2);
        let at = |c: &Vec<f32>, x: f64, y: f64| {
            let (u, v) = crop.to_patch(x, y);
            c[v.round() as usize * INPUT_SIZE + u.round() as usize]
        };
        assert!((at(&ch[0], 100.0, 80.0) - 255.0).abs() < 1e-3);
        assert!(at(&ch[0], 80.0, 60.0).abs() < 1e-3);
        assert!((at(&ch[1], 100.0, 80.0) - 255.0).abs() < 1e-3, "near is bright");
        assert!(at(&ch[1], 80.0, 60.0).abs() < 1e-3);
        assert!(ch.iter().all(|c| c.len() == INPUT_SIZE * INPUT_SIZE && c.iter().all(|v| (0.0..=255.0).contains(v))));
    }

    #[test]
    fn relative_depth_is_metric_whatever_the_unit() {
        // A floor 0.7 m away with a block 20 mm high at (100, 80) and a hole, in millimetre
        // and in 0.1 mm units: the same patch, the block 20/40 of the half-range above the floor.
        let (w, h) = (200u32, 160u32);
        let scene = |per_mm: u16| {
            let mut units = vec![700 * per_mm; (w * h) as usize];
            for y in 60..100 {
                for x in 80..121 {
                    units[(y * w + x) as usize] = 680 * per_mm;
                }
            }
            for y in 68..73 {
                for x in 88..93 {
                    units[(y * w + x) as usize] = 0;
                }
            }
            DepthImage::new(w, h, units, 0.001 / per_mm as f64)
        };
        let crop = Crop::inside(100.0, 80.0, 100.0, w, h);
        let mm = extract_as(&scene(1), None, &crop, DepthNorm::Relative);
        let tenth = extract_as(&scene(10), None, &crop, DepthNorm::Relative);
        assert_eq!(mm, tenth);
        let at = |x: f64, y: f64| {
            let (u, v) = crop.to_patch(x, y);
            mm[0][v.round() as usize * INPUT_SIZE + u.round() as usize]
        };
        // The crop centre is on the block: the block is 128, the floor 20 mm lower.
        assert_eq!(at(100.0, 80.0), 128.0);
        assert_eq!(at(60.0, 40.0), (128.0f32 - 127.0 * 0.5).round());
        assert_eq!(at(90.0, 70.0), 0.0, "no reading");
        assert_eq!(DepthNorm::from_name(DepthNorm::Relative.name()), Some(DepthNorm::Relative));
    }

    /// One bilinear sample per output pixel: the definition `resample`'s two passes must equal.
    fn direct(depth: &DepthImage, crop: &Crop) -> Vec<f32> {
        let (w, h) = (depth.width, depth.height);
        let (x0, y0, x1, y1) = window(crop, w, h);
        let (ww, wh) = (x1 - x0 + 1, y1 - y0 + 1);
        let mut win = Vec::new();
        for y in y0..=y1 {
            win.extend((x0..=x1).map(|x| {
                let u = depth.units[y * w as usize + x];
                (u != 0).then_some(u as f32)
            }));
        }
        let norm = normalise(&win, true);
        let mut out = Vec::new();
        for v in 0..INPUT_SIZE {
            let ty = tap(crop.to_image(0.0, v as f64).1 - y0 as f64, wh);
            for u in 0..INPUT_SIZE {
                let tx = tap(crop.to_image(u as f64, 0.0).0 - x0 as f64, ww);
                let at = |row: usize, i: usize| norm[row * ww + i];
                let top = at(ty.i0, tx.i0) * (1.0 - tx.f) + at(ty.i0, tx.i1) * tx.f;
                let bottom = at(ty.i1, tx.i0) * (1.0 - tx.f) + at(ty.i1, tx.i1) * tx.f;
                let v = top * (1.0 - ty.f) + bottom * ty.f;
                out.push(((v + 0.5) as i32).clamp(0, 255) as f32);
            }
        }
        out
    }

    #[test]
    fn resample_equals_one_bilinear_sample_per_pixel() {
        let mut rng = Rng::new(11);
        let (w, h) = (160u32, 120u32);
        let units: Vec<u16> =
            (0..w * h).map(|i| if i % 97 == 0 { 0 } else { 600 + (rng.below(400) as u16) + (i % 7) as u16 }).collect();
        let depth = DepthImage::new(w, h, units, 0.001);
        // Enlarged, shrunk, at the borders, and larger than the image.
        for side in [23.0, 57.5, 140.0, 300.0, 400.0] {
            for _ in 0..6 {
                let crop = Crop::inside(rng.range(-20.0, 180.0), rng.range(-20.0, 140.0), side, w, h);
                let ours = extract(&depth, None, &crop);
                assert_eq!(ours[0], direct(&depth, &crop), "{crop:?}");
            }
        }
    }

    #[test]
    fn center_depth_widens_over_holes() {
        let mut d = DepthImage::new(20, 20, vec![500; 400], 0.001);
        for y in 5..15 {
            for x in 5..15 {
                d.units[y * 20 + x] = 0;
            }
        }
        assert_eq!(center_depth(&d, 10.0, 10.0), Some(0.5));
        assert_eq!(center_depth(&DepthImage::new(4, 4, vec![0; 16], 0.001), 1.0, 1.0), None);
        assert!((patch_side(475.0, 0.04, 0.7) - 54.285714).abs() < 1e-5);
    }
}
