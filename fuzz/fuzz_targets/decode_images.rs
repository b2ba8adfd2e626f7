//! Depth (16-bit PNG, NPY) and IR decoding: any bytes give an image or an error, never a panic,
//! and a decoded image respects the size limits.
#![no_main]

use grasplab::imaging::{Limits, decode_depth, decode_ir, read_npy_f32};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let limits = Limits { max_width: 512, max_height: 512 };
    if let Ok(d) = decode_depth(data, 0.001, limits) {
        assert!(d.width <= 512 && d.height <= 512);
        assert_eq!(d.units.len(), (d.width * d.height) as usize);
    }
    if let Ok(ir) = decode_ir(data, limits) {
        assert_eq!(ir.data.len(), (ir.width * ir.height) as usize);
    }
    if let Ok((shape, values)) = read_npy_f32(data) {
        assert_eq!(shape.iter().product::<usize>(), values.len());
    }
});
