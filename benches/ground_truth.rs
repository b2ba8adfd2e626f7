//! The ground-truth processor at the default 99 angles:
//! - `ground_truth_640x480_99_angles`: a 640×480 bin-like depth map in millimetres (target
//!   ≤ 100 ms on the 2-core development machine);
//! - `ground_truth_real_0.1mm`: the real RealSense frames of `tests/fixtures/arc-parallel-jaw`,
//!   depth in 0.1 mm units, fx 619.87 (target ≤ 150 ms).
//!
//! Run: `cargo bench --bench ground_truth`.

use criterion::{Criterion, criterion_group, criterion_main};
use grasplab::ground_truth::{self, Params};
use grasplab::imaging::DepthImage;

/// A bin seen from above in millimetres: floor at 700 mm, walls rising to a rim at 560 mm,
/// and 40 chain-link-like rectangular frames lying at random heights, some stacked.
fn bin_depth() -> DepthImage {
    let (w, h) = (640u32, 480u32);
    let mut units = vec![700u16; (w * h) as usize];
    let mut seed = 0x9E3779B97F4A7C15u64;
    let mut rnd = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    for y in 0..h {
        for x in 0..w {
            let edge = x.min(y).min(w - 1 - x).min(h - 1 - y) as f64;
            if edge < 40.0 {
                units[(y * w + x) as usize] = (560.0 + 140.0 * edge / 40.0) as u16;
            }
            // Sensor noise of ±1 mm and a few missing readings.
            let i = (y * w + x) as usize;
            let n = rnd();
            if n < 0.01 {
                units[i] = 0;
            } else if units[i] != 0 {
                units[i] = (units[i] as f64 + (n * 3.0).floor() - 1.0) as u16;
            }
        }
    }
    for _ in 0..40 {
        let (cx, cy) = (60.0 + rnd() * 520.0, 60.0 + rnd() * 360.0);
        let (a, len, wid, bar) = (rnd() * std::f64::consts::PI, 30.0 + rnd() * 30.0, 15.0 + rnd() * 12.0, 4.0);
        let top = (640.0 + rnd() * 50.0) as u16;
        let (c, s) = (a.cos(), a.sin());
        for y in (cy - 40.0) as i32..(cy + 40.0) as i32 {
            for x in (cx - 40.0) as i32..(cx + 40.0) as i32 {
                let (dx, dy) = (x as f64 - cx, y as f64 - cy);
                let (lu, lv) = ((dx * c + dy * s).abs(), (-dx * s + dy * c).abs());
                let on_frame = lu <= len / 2.0 && lv <= wid / 2.0 && (lu > len / 2.0 - bar || lv > wid / 2.0 - bar);
                if on_frame && x >= 0 && y >= 0 && (x as u32) < w && (y as u32) < h {
                    let i = (y as u32 * w + x as u32) as usize;
                    if units[i] == 0 || units[i] > top {
                        units[i] = top;
                    }
                }
            }
        }
    }
    DepthImage::new(w, h, units, 0.001)
}

fn bench(c: &mut Criterion) {
    let depth = bin_depth();
    let params = Params::default();
    let gt = ground_truth::compute(&depth, &params, false).unwrap();
    eprintln!("bin map: {} graspable pixels of {}", gt.count(), gt.mask.len());
    let mut g = c.benchmark_group("ground_truth_640x480_99_angles");
    g.sample_size(20);
    g.bench_function("mask", |b| b.iter(|| ground_truth::compute(&depth, &params, false).unwrap()));
    g.bench_function("mask_and_angles", |b| b.iter(|| ground_truth::compute(&depth, &params, true).unwrap()));
    g.finish();

    let mut g = c.benchmark_group("ground_truth_real_0.1mm");
    g.sample_size(20);
    let params = Params { fx: 619.87, ..Params::default() };
    for name in ["input-0", "input-1"] {
        let path = format!("{}/tests/fixtures/arc-parallel-jaw/{name}.depth.png", env!("CARGO_MANIFEST_DIR"));
        let bytes = std::fs::read(&path).expect("the real frame is in the fixtures");
        let depth = grasplab::imaging::decode_depth(&bytes, 0.0001, Default::default()).expect("a depth PNG");
        g.bench_function(format!("{name}/mask"), |b| b.iter(|| ground_truth::compute(&depth, &params, false).unwrap()));
        g.bench_function(format!("{name}/mask_and_angles"), |b| {
            b.iter(|| ground_truth::compute(&depth, &params, true).unwrap())
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
