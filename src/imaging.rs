//! Decoding and validating depth, IR and RGB images; 8-bit renderings and overlays (SPEC §1).
//!
//! Every decoder returns a one-line, specific [`ImagingError`] on bad input and never panics.

use std::io::Cursor;

use image::{DynamicImage, ImageFormat, ImageReader};

/// Size limits applied before an image is decoded, so a huge header cannot exhaust memory.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Largest accepted width in pixels (default 4096).
    pub max_width: u32,
    /// Largest accepted height in pixels (default 4096).
    pub max_height: u32,
}

/// The largest accepted width or height by default, in pixels.
pub const DEFAULT_MAX_SIZE: u32 = 4096;

impl Limits {
    /// Square limits: at most `size` pixels on each side.
    pub const fn square(size: u32) -> Self {
        Self { max_width: size, max_height: size }
    }
}

impl Default for Limits {
    fn default() -> Self {
        Self::square(DEFAULT_MAX_SIZE)
    }
}

/// What was wrong with an image.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ImagingError {
    /// The bytes are not a PNG, JPEG or NPY file.
    #[error("{what} is not an image: {detail}")]
    NotAnImage {
        /// Which input ("depth", "ir", "rgb").
        what: &'static str,
        /// What the decoder said.
        detail: String,
    },
    /// The image decoded but has the wrong kind of pixels for its role.
    #[error("{what} has the wrong pixel format: {detail}")]
    WrongFormat {
        /// Which input.
        what: &'static str,
        /// What was found and what is expected.
        detail: String,
    },
    /// A depth value that cannot be a reading (NaN, negative, out of the 16-bit range).
    #[error("depth value at (x={x}, y={y}) is invalid: {detail}")]
    InvalidValue {
        /// Column of the first bad value.
        x: u32,
        /// Row of the first bad value.
        y: u32,
        /// What is wrong with it.
        detail: String,
    },
    /// Zero width or height.
    #[error("{what} is empty (0 pixels)")]
    Empty {
        /// Which input.
        what: &'static str,
    },
    /// Larger than the configured limit.
    #[error("{what} is {width}×{height}, larger than the limit {max_width}×{max_height}")]
    TooLarge {
        /// Which input.
        what: &'static str,
        /// Its width.
        width: u32,
        /// Its height.
        height: u32,
        /// The width limit.
        max_width: u32,
        /// The height limit.
        max_height: u32,
    },
    /// A malformed NumPy file.
    #[error("depth .npy is malformed: {0}")]
    Npy(String),
    /// Two images of one scene differ in size.
    #[error("{what} is {width}×{height} but depth is {depth_width}×{depth_height}")]
    SizeMismatch {
        /// Which input.
        what: &'static str,
        /// Its width.
        width: u32,
        /// Its height.
        height: u32,
        /// The depth image's width.
        depth_width: u32,
        /// The depth image's height.
        depth_height: u32,
    },
    /// Encoding an output PNG failed.
    #[error("could not encode PNG: {0}")]
    Encode(String),
}

/// A depth image: integer units, `scale` metres per unit, `0` = no reading (SPEC §1).
#[derive(Debug, Clone, PartialEq)]
pub struct DepthImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Row-major depth units.
    pub units: Vec<u16>,
    /// Metres per unit.
    pub scale: f64,
}

impl DepthImage {
    /// A depth image after checking the buffer matches the size.
    pub fn new(width: u32, height: u32, units: Vec<u16>, scale: f64) -> Self {
        assert_eq!(units.len(), width as usize * height as usize, "depth buffer size");
        Self { width, height, units, scale }
    }

    /// The depth at `(x, y)` in metres, `None` where there is no reading.
    pub fn metres(&self, x: u32, y: u32) -> Option<f64> {
        let u = self.units[y as usize * self.width as usize + x as usize];
        (u != 0).then_some(u as f64 * self.scale)
    }

    /// Whether any pixel within `r` px (a square) of `(x, y)` has a reading: where a pose's
    /// centre lies on a part the sensor lost, nothing in the depth says there is one.
    pub fn reads_within(&self, x: f64, y: f64, r: i64) -> bool {
        let (w, h) = (self.width as i64, self.height as i64);
        let (cx, cy) = (x.round() as i64, y.round() as i64);
        ((cy - r).max(0)..=(cy + r).min(h - 1))
            .any(|yy| ((cx - r).max(0)..=(cx + r).min(w - 1)).any(|xx| self.units[(yy * w + xx) as usize] != 0))
    }

    /// The depth as 8-bit grey for display: near is bright, far is dark, no reading is black.
    /// The valid readings are stretched over 1..=255 so that black stays reserved for holes.
    pub fn to_gray8(&self) -> Vec<u8> {
        let valid = self.units.iter().copied().filter(|&u| u != 0);
        let (lo, hi) = valid.fold((u16::MAX, 0u16), |(lo, hi), u| (lo.min(u), hi.max(u)));
        let span = (hi.saturating_sub(lo)).max(1) as f64;
        self.units
            .iter()
            .map(|&u| if u == 0 { 0 } else { (255.0 - 254.0 * (u - lo) as f64 / span).round() as u8 })
            .collect()
    }

    /// Encodes the original units as a 16-bit grey PNG.
    pub fn to_png16(&self) -> Result<Vec<u8>, ImagingError> {
        let img = image::ImageBuffer::<image::Luma<u16>, _>::from_raw(self.width, self.height, self.units.clone())
            .ok_or_else(|| ImagingError::Encode("buffer size".into()))?;
        encode(DynamicImage::ImageLuma16(img))
    }
}

/// An IR image: 8- or 16-bit grey.
#[derive(Debug, Clone, PartialEq)]
pub struct IrImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Row-major intensities.
    pub data: Vec<u16>,
    /// 8 or 16.
    pub bits: u8,
}

impl IrImage {
    /// The IR as 8-bit grey: 8-bit input unchanged, 16-bit stretched from its min to its max.
    pub fn to_gray8(&self) -> Vec<u8> {
        if self.bits == 8 {
            return self.data.iter().map(|&v| v as u8).collect();
        }
        let lo = self.data.iter().copied().min().unwrap_or(0);
        let hi = self.data.iter().copied().max().unwrap_or(0);
        let span = (hi - lo).max(1) as f64;
        self.data.iter().map(|&v| (255.0 * (v - lo) as f64 / span).round() as u8).collect()
    }
}

fn is_png(b: &[u8]) -> bool {
    b.starts_with(b"\x89PNG\r\n\x1a\n")
}
fn is_npy(b: &[u8]) -> bool {
    b.starts_with(b"\x93NUMPY")
}
fn is_jpeg(b: &[u8]) -> bool {
    b.starts_with(&[0xFF, 0xD8, 0xFF])
}

fn check_size(what: &'static str, w: u32, h: u32, limits: Limits) -> Result<(), ImagingError> {
    if w == 0 || h == 0 {
        return Err(ImagingError::Empty { what });
    }
    if w > limits.max_width || h > limits.max_height {
        return Err(ImagingError::TooLarge {
            what,
            width: w,
            height: h,
            max_width: limits.max_width,
            max_height: limits.max_height,
        });
    }
    Ok(())
}

/// Decodes PNG/JPEG bytes after checking the header's size against the limits.
fn decode_raster(
    what: &'static str,
    bytes: &[u8],
    format: ImageFormat,
    limits: Limits,
) -> Result<DynamicImage, ImagingError> {
    let not_image = |e: image::ImageError| ImagingError::NotAnImage { what, detail: e.to_string() };
    let reader = ImageReader::with_format(Cursor::new(bytes), format);
    let (w, h) = reader.into_dimensions().map_err(not_image)?;
    check_size(what, w, h, limits)?;
    let mut reader = ImageReader::with_format(Cursor::new(bytes), format);
    let mut l = image::Limits::default();
    l.max_image_width = Some(limits.max_width);
    l.max_image_height = Some(limits.max_height);
    reader.limits(l);
    reader.decode().map_err(not_image)
}

fn describe(img: &DynamicImage) -> &'static str {
    match img {
        DynamicImage::ImageLuma8(_) => "8-bit grey",
        DynamicImage::ImageLumaA8(_) => "8-bit grey with alpha",
        DynamicImage::ImageLuma16(_) => "16-bit grey",
        DynamicImage::ImageLumaA16(_) => "16-bit grey with alpha",
        DynamicImage::ImageRgb8(_) | DynamicImage::ImageRgb16(_) => "colour (RGB)",
        DynamicImage::ImageRgba8(_) | DynamicImage::ImageRgba16(_) => "colour (RGBA)",
        _ => "an unsupported pixel type",
    }
}

/// Decodes a depth image: a 16-bit single-channel PNG of units (`scale` metres each), or a
/// NumPy `.npy` (float32/float64 metres, converted to units of `scale`; or uint16 units),
/// shaped H×W or H×W×1 (SPEC §1).
pub fn decode_depth(bytes: &[u8], scale: f64, limits: Limits) -> Result<DepthImage, ImagingError> {
    const WHAT: &str = "depth";
    if bytes.is_empty() {
        return Err(ImagingError::NotAnImage { what: WHAT, detail: "the file is empty".into() });
    }
    if is_npy(bytes) {
        return decode_npy_depth(bytes, scale, limits);
    }
    if !is_png(bytes) {
        return Err(ImagingError::NotAnImage {
            what: WHAT,
            detail: "expected a 16-bit PNG or a NumPy .npy file".into(),
        });
    }
    let img = decode_raster(WHAT, bytes, ImageFormat::Png, limits)?;
    match img {
        DynamicImage::ImageLuma16(buf) => {
            let (w, h) = buf.dimensions();
            Ok(DepthImage::new(w, h, buf.into_raw(), scale))
        }
        other => Err(ImagingError::WrongFormat {
            what: WHAT,
            detail: format!("{} PNG; depth must be 16-bit single-channel integer units", describe(&other)),
        }),
    }
}

/// Decodes an IR image: an 8- or 16-bit single-channel PNG.
pub fn decode_ir(bytes: &[u8], limits: Limits) -> Result<IrImage, ImagingError> {
    const WHAT: &str = "ir";
    if !is_png(bytes) {
        return Err(ImagingError::NotAnImage { what: WHAT, detail: "expected an 8- or 16-bit grey PNG".into() });
    }
    match decode_raster(WHAT, bytes, ImageFormat::Png, limits)? {
        DynamicImage::ImageLuma8(buf) => {
            let (width, height) = buf.dimensions();
            let data = buf.into_raw().into_iter().map(u16::from).collect();
            Ok(IrImage { width, height, data, bits: 8 })
        }
        DynamicImage::ImageLuma16(buf) => {
            let (width, height) = buf.dimensions();
            Ok(IrImage { width, height, data: buf.into_raw(), bits: 16 })
        }
        other => Err(ImagingError::WrongFormat {
            what: WHAT,
            detail: format!("{} PNG; IR must be single-channel grey", describe(&other)),
        }),
    }
}

/// Decodes an RGB image from PNG or JPEG (alpha and grey are converted to RGB).
pub fn decode_rgb(bytes: &[u8], limits: Limits) -> Result<image::RgbImage, ImagingError> {
    const WHAT: &str = "rgb";
    let format = if is_png(bytes) {
        ImageFormat::Png
    } else if is_jpeg(bytes) {
        ImageFormat::Jpeg
    } else {
        return Err(ImagingError::NotAnImage { what: WHAT, detail: "expected a PNG or JPEG".into() });
    };
    Ok(decode_raster(WHAT, bytes, format, limits)?.to_rgb8())
}

/// Decodes a depth image and, when given, the IR image taken with it, and checks that they are
/// the same size: what every entry point (upload, inference, CLI) does with a frame.
pub fn decode_depth_ir(
    depth: &[u8],
    ir: Option<&[u8]>,
    scale: f64,
    limits: Limits,
) -> Result<(DepthImage, Option<IrImage>), ImagingError> {
    let depth = decode_depth(depth, scale, limits)?;
    let ir = match ir {
        Some(bytes) => {
            let ir = decode_ir(bytes, limits)?;
            check_same_size("ir", ir.width, ir.height, &depth)?;
            Some(ir)
        }
        None => None,
    };
    Ok((depth, ir))
}

/// Checks that another channel has the depth image's size.
pub fn check_same_size(what: &'static str, width: u32, height: u32, depth: &DepthImage) -> Result<(), ImagingError> {
    if (width, height) != (depth.width, depth.height) {
        return Err(ImagingError::SizeMismatch {
            what,
            width,
            height,
            depth_width: depth.width,
            depth_height: depth.height,
        });
    }
    Ok(())
}

/// The parsed header of a `.npy` file.
struct NpyHeader {
    descr: String,
    fortran: bool,
    shape: Vec<usize>,
    data_offset: usize,
}

fn npy_err(s: impl Into<String>) -> ImagingError {
    ImagingError::Npy(s.into())
}

fn parse_npy_header(bytes: &[u8]) -> Result<NpyHeader, ImagingError> {
    if bytes.len() < 10 {
        return Err(npy_err("truncated header"));
    }
    let major = bytes[6];
    let (len, start): (usize, usize) = match major {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 => {
            if bytes.len() < 12 {
                return Err(npy_err("truncated header"));
            }
            (u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize, 12)
        }
        v => return Err(npy_err(format!("unsupported format version {v}"))),
    };
    let end = start.checked_add(len).filter(|&e| e <= bytes.len()).ok_or_else(|| npy_err("truncated header"))?;
    let header = std::str::from_utf8(&bytes[start..end]).map_err(|_| npy_err("header is not text"))?;
    let field = |key: &str| -> Result<&str, ImagingError> {
        let k = header.find(key).ok_or_else(|| npy_err(format!("header has no {key}")))?;
        let rest = &header[k + key.len()..];
        let colon = rest.find(':').ok_or_else(|| npy_err(format!("header {key} has no value")))?;
        Ok(rest[colon + 1..].trim_start())
    };
    let descr_v = field("'descr'")?;
    // The value is a quoted string; anything else (found by fuzzing: a multi-byte first
    // character) is refused rather than sliced.
    let q = descr_v
        .chars()
        .next()
        .filter(|c| *c == '\'' || *c == '"')
        .ok_or_else(|| npy_err("descr is not a quoted string"))?;
    let descr = descr_v[1..].split(q).next().unwrap_or("").to_string();
    let fortran = field("'fortran_order'")?.starts_with("True");
    let shape_v = field("'shape'")?;
    let open = shape_v.strip_prefix('(').ok_or_else(|| npy_err("shape is not a tuple"))?;
    let close = open.find(')').ok_or_else(|| npy_err("shape is not a tuple"))?;
    let shape = open[..close]
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse::<usize>().map_err(|_| npy_err(format!("bad shape entry {s:?}"))))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(NpyHeader { descr, fortran, shape, data_offset: end })
}

/// Reads a C-ordered little-endian float32 `.npy` array: `(shape, values)`.
pub fn read_npy_f32(bytes: &[u8]) -> Result<(Vec<usize>, Vec<f32>), ImagingError> {
    if !is_npy(bytes) {
        return Err(npy_err("not a .npy file"));
    }
    let h = parse_npy_header(bytes)?;
    if h.descr != "<f4" || h.fortran {
        return Err(npy_err(format!("dtype {:?} (fortran {}); expected C-ordered <f4", h.descr, h.fortran)));
    }
    let n: usize = h.shape.iter().product();
    let data = &bytes[h.data_offset..];
    if data.len() < n * 4 {
        return Err(npy_err(format!("data holds {} bytes, shape needs {}", data.len(), n * 4)));
    }
    let values = data[..n * 4].chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
    Ok((h.shape, values))
}

fn decode_npy_depth(bytes: &[u8], scale: f64, limits: Limits) -> Result<DepthImage, ImagingError> {
    let h = parse_npy_header(bytes)?;
    let (height, width) = match h.shape.as_slice() {
        [hh, ww] | [hh, ww, 1] => (*hh, *ww),
        s => return Err(npy_err(format!("shape {s:?}; expected H×W or H×W×1"))),
    };
    let w32 = u32::try_from(width).unwrap_or(u32::MAX);
    let h32 = u32::try_from(height).unwrap_or(u32::MAX);
    check_size("depth", w32, h32, limits)?;
    let (kind, size, big) = match h.descr.as_str() {
        "<f4" => ('f', 4, false),
        ">f4" => ('f', 4, true),
        "<f8" => ('f', 8, false),
        ">f8" => ('f', 8, true),
        "<u2" => ('u', 2, false),
        ">u2" => ('u', 2, true),
        d => {
            return Err(npy_err(format!("dtype {d:?}; expected float32/float64 metres or uint16 units")));
        }
    };
    let n = width * height;
    let data = &bytes[h.data_offset..];
    if data.len() < n * size {
        return Err(npy_err(format!("data holds {} bytes, shape needs {}", data.len(), n * size)));
    }
    let mut units = vec![0u16; n];
    for i in 0..n {
        let b = &data[i * size..(i + 1) * size];
        // Fortran order stores columns contiguously: element i is (row i % H, col i / H).
        let (row, col) = if h.fortran { (i % height, i / height) } else { (i / width, i % width) };
        let at = |detail: String| ImagingError::InvalidValue { x: col as u32, y: row as u32, detail };
        let u = match (kind, size) {
            ('u', _) => {
                let a = [b[0], b[1]];
                if big { u16::from_be_bytes(a) } else { u16::from_le_bytes(a) }
            }
            (_, 4) => {
                let a = [b[0], b[1], b[2], b[3]];
                let v = if big { f32::from_be_bytes(a) } else { f32::from_le_bytes(a) };
                metres_to_units(v as f64, scale).map_err(at)?
            }
            _ => {
                let mut a = [0u8; 8];
                a.copy_from_slice(b);
                let v = if big { f64::from_be_bytes(a) } else { f64::from_le_bytes(a) };
                metres_to_units(v, scale).map_err(at)?
            }
        };
        units[row * width + col] = u;
    }
    Ok(DepthImage::new(w32, h32, units, scale))
}

/// Converts metres to integer units; `0.0` stays "no reading".
fn metres_to_units(v: f64, scale: f64) -> Result<u16, String> {
    if v.is_nan() {
        return Err("NaN metres".into());
    }
    if v < 0.0 {
        return Err(format!("negative depth {v} m"));
    }
    let u = (v / scale).round();
    if !u.is_finite() || u > u16::MAX as f64 {
        return Err(format!("{v} m does not fit 16-bit units of {scale} m"));
    }
    Ok(u as u16)
}

fn encode(img: DynamicImage) -> Result<Vec<u8>, ImagingError> {
    use image::ImageEncoder;
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    let mut out = Vec::new();
    // Fast compression: encoding sits on the upload path, and files stay within ~10 % of the default's size.
    let enc = PngEncoder::new_with_quality(&mut out, CompressionType::Fast, FilterType::Adaptive);
    enc.write_image(img.as_bytes(), img.width(), img.height(), img.color().into())
        .map_err(|e| ImagingError::Encode(e.to_string()))?;
    Ok(out)
}

/// Encodes 8-bit grey pixels as PNG.
pub fn png_gray8(width: u32, height: u32, data: Vec<u8>) -> Result<Vec<u8>, ImagingError> {
    let img =
        image::GrayImage::from_raw(width, height, data).ok_or_else(|| ImagingError::Encode("buffer size".into()))?;
    encode(DynamicImage::ImageLuma8(img))
}

/// Encodes an RGB image as PNG.
pub fn png_rgb8(img: image::RgbImage) -> Result<Vec<u8>, ImagingError> {
    encode(DynamicImage::ImageRgb8(img))
}

/// The ground-truth overlay: the depth as 8-bit grey with graspable pixels pure green (SPEC §3).
pub fn overlay(depth: &DepthImage, mask: &[bool]) -> image::RgbImage {
    let grey = depth.to_gray8();
    let mut img = image::RgbImage::new(depth.width, depth.height);
    for (i, px) in img.pixels_mut().enumerate() {
        *px = if mask[i] { image::Rgb([0, 255, 0]) } else { image::Rgb([grey[i]; 3]) };
    }
    img
}

/// Writes a `.npy` (version 1) file body for a C-ordered array of little-endian values.
pub fn npy_bytes(descr: &str, shape: &[usize], data: &[u8]) -> Vec<u8> {
    let shape_s = match shape {
        [one] => format!("({one},)"),
        s => format!("({})", s.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(", ")),
    };
    let mut header = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape_s}, }}");
    // Pad so the data starts on a 64-byte boundary, as numpy writes it.
    let total = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - total % 64) % 64));
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(data);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_npy_header_with_a_multibyte_value_is_refused_not_sliced() {
        // Found by `cargo fuzz run decode_images`: it used to panic on a char boundary.
        let bytes: &[u8] = &[
            147, 78, 85, 77, 80, 89, 1, 0, 60, 0, 123, 39, 100, 101, 115, 99, 114, 39, 122, 32, 39, 60, 117, 50, 39,
            44, 32, 39, 102, 111, 114, 116, 114, 97, 110, 95, 111, 114, 100, 101, 114, 39, 58, 221, 185, 97, 108, 115,
            101, 44, 32, 39, 115, 104, 97, 112, 101, 39, 60, 102, 52, 51, 44, 51, 44, 32, 41, 61, 125, 10, 188, 188, 2,
            2, 188, 2, 188, 2, 188, 2, 188, 2, 68, 73, 2,
        ];
        assert!(decode_depth(bytes, 0.001, Limits::default()).is_err());
        assert!(read_npy_f32(bytes).is_err());
    }

    fn gray16_png(w: u32, h: u32, v: u16) -> Vec<u8> {
        DepthImage::new(w, h, vec![v; (w * h) as usize], 0.001).to_png16().unwrap()
    }

    #[test]
    fn a_reading_within_the_window_counts_and_one_beyond_does_not() {
        let mut units = vec![0u16; 10 * 8];
        units[3 * 10 + 7] = 500;
        let d = DepthImage::new(10, 8, units, 0.001);
        assert!(d.reads_within(5.0, 3.0, 2) && d.reads_within(7.4, 3.4, 0));
        assert!(!d.reads_within(4.0, 3.0, 2) && !d.reads_within(7.0, 6.0, 2));
        // At the border the window is cut, not wrapped.
        assert!(!d.reads_within(0.0, 4.0, 2) && d.reads_within(9.0, 1.0, 2));
    }

    #[test]
    fn depth_png_round_trips() {
        let d = DepthImage::new(3, 2, vec![0, 1, 2, 500, 600, 65535], 0.001);
        let back = decode_depth(&d.to_png16().unwrap(), 0.001, Limits::default()).unwrap();
        assert_eq!(back, d);
        assert_eq!(back.metres(0, 0), None);
        assert_eq!(back.metres(0, 1), Some(0.5));
    }

    #[test]
    fn bad_depth_inputs_are_named() {
        let l = Limits::default();
        assert!(matches!(decode_depth(b"hello", 0.001, l), Err(ImagingError::NotAnImage { .. })));
        assert!(matches!(decode_depth(b"", 0.001, l), Err(ImagingError::NotAnImage { .. })));
        let g8 = png_gray8(4, 4, vec![7; 16]).unwrap();
        let e = decode_depth(&g8, 0.001, l).unwrap_err();
        assert!(e.to_string().contains("8-bit grey"), "{e}");
        let rgb = png_rgb8(image::RgbImage::new(4, 4)).unwrap();
        assert!(decode_depth(&rgb, 0.001, l).unwrap_err().to_string().contains("colour"));
        let big = gray16_png(50, 20, 3);
        let small = Limits { max_width: 40, max_height: 40 };
        assert!(matches!(decode_depth(&big, 0.001, small), Err(ImagingError::TooLarge { .. })));
        let mut truncated = big.clone();
        truncated.truncate(big.len() / 2);
        assert!(decode_depth(&truncated, 0.001, l).is_err());
    }

    #[test]
    fn npy_float_and_uint_depths() {
        let vals: [f32; 6] = [0.0, 0.5, 0.75, 1.0, 0.001, 0.25];
        let data: Vec<u8> = vals.iter().flat_map(|v| v.to_le_bytes()).collect();
        let npy = npy_bytes("<f4", &[2, 3, 1], &data);
        let d = decode_depth(&npy, 0.001, Limits::default()).unwrap();
        assert_eq!((d.width, d.height), (3, 2));
        assert_eq!(d.units, vec![0, 500, 750, 1000, 1, 250]);

        let data: Vec<u8> = [1u16, 2, 3, 4].iter().flat_map(|v| v.to_le_bytes()).collect();
        let npy = npy_bytes("<u2", &[2, 2], &data);
        assert_eq!(decode_depth(&npy, 0.001, Limits::default()).unwrap().units, vec![1, 2, 3, 4]);

        let data: Vec<u8> = [0.5f64, f64::NAN].iter().flat_map(|v| v.to_le_bytes()).collect();
        let e = decode_depth(&npy_bytes("<f8", &[1, 2], &data), 0.001, Limits::default()).unwrap_err();
        assert_eq!(e.to_string(), "depth value at (x=1, y=0) is invalid: NaN metres");
        let data: Vec<u8> = [-0.5f64].iter().flat_map(|v| v.to_le_bytes()).collect();
        let e = decode_depth(&npy_bytes("<f8", &[1, 1], &data), 0.001, Limits::default()).unwrap_err();
        assert!(e.to_string().contains("negative"));
        let e = decode_depth(&npy_bytes("<i8", &[1, 1], &[0; 8]), 0.001, Limits::default()).unwrap_err();
        assert!(e.to_string().contains("dtype"));
        let e = decode_depth(&npy_bytes("<u2", &[2, 2, 3], &[0; 24]), 0.001, Limits::default()).unwrap_err();
        assert!(e.to_string().contains("shape"));
        let e = decode_depth(&npy_bytes("<u2", &[0, 2], &[]), 0.001, Limits::default()).unwrap_err();
        assert!(matches!(e, ImagingError::Empty { .. }));
        let e = decode_depth(&npy_bytes("<u2", &[2, 2], &[0; 3]), 0.001, Limits::default()).unwrap_err();
        assert!(e.to_string().contains("data holds"));
    }

    #[test]
    fn ir_accepts_8_and_16_bit() {
        let ir8 = decode_ir(&png_gray8(2, 1, vec![0, 200]).unwrap(), Limits::default()).unwrap();
        assert_eq!((ir8.bits, ir8.to_gray8()), (8, vec![0, 200]));
        let ir16 = decode_ir(&gray16_png(2, 2, 9), Limits::default()).unwrap();
        assert_eq!(ir16.bits, 16);
        assert!(decode_ir(b"junk", Limits::default()).is_err());
    }
}

/// A grasp to draw: centre, closing-axis angle, opening in pixels and score in [0, 1].
#[derive(Debug, Clone, Copy)]
pub struct DrawnGrasp {
    /// Centre x.
    pub x: f64,
    /// Centre y.
    pub y: f64,
    /// Closing-axis angle (radians).
    pub theta: f64,
    /// Length of the drawn closing line in pixels.
    pub length: f64,
    /// Success probability: brighter green is surer.
    pub score: f32,
}

/// Draws grasps on a grey image as the thesis's Fig. 3.19–3.21 do: a line along the closing
/// axis with a short bar for each plate, green, brighter for higher scores.
pub fn draw_grasps(width: u32, height: u32, gray: &[u8], grasps: &[DrawnGrasp]) -> image::RgbImage {
    let mut img = image::RgbImage::from_fn(width, height, |x, y| {
        let v = gray.get((y * width + x) as usize).copied().unwrap_or(0);
        image::Rgb([v, v, v])
    });
    let mut plot = |x: f64, y: f64, c: image::Rgb<u8>| {
        let (xi, yi) = (x.round() as i64, y.round() as i64);
        for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
            let (px, py) = (xi + dx, yi + dy);
            if px >= 0 && py >= 0 && (px as u32) < width && (py as u32) < height {
                img.put_pixel(px as u32, py as u32, c);
            }
        }
    };
    let mut line = |x0: f64, y0: f64, x1: f64, y1: f64, c: image::Rgb<u8>| {
        let steps = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as usize).max(1);
        for i in 0..=steps {
            let t = i as f64 / steps as f64;
            plot(x0 + t * (x1 - x0), y0 + t * (y1 - y0), c);
        }
    };
    for g in grasps {
        let s = g.score.clamp(0.0, 1.0);
        let c = image::Rgb([0, (120.0 + 135.0 * s) as u8, 0]);
        let (ux, uy) = (g.theta.cos(), g.theta.sin());
        let (vx, vy) = (-uy, ux);
        let h = g.length / 2.0;
        line(g.x - h * ux, g.y - h * uy, g.x + h * ux, g.y + h * uy, c);
        let bar = (g.length / 4.0).max(3.0);
        for side in [-1.0, 1.0] {
            let (px, py) = (g.x + side * h * ux, g.y + side * h * uy);
            line(px - bar * vx, py - bar * vy, px + bar * vx, py + bar * vy, image::Rgb([255, 60, 60]));
        }
    }
    img
}
