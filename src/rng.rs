//! The crate's deterministic random generators, so that datasets, evaluations and synthetic
//! scenes are identical per seed across platforms and crate versions.
//!
//! There are two generators on purpose, both built on [`splitmix64`]:
//! - [`Rng`] (plain SplitMix64) draws the dataset split, the random patches and the
//!   evaluation's sampling;
//! - [`Xoshiro256`] (xoshiro256** seeded through SplitMix64) draws the synthetic scenes of
//!   [`crate::synth`].
//!
//! They are different algorithms with different streams, and both streams are fixed: a
//! dataset export and a synthetic scene of a given seed must come out byte for byte as
//! before. Replacing either by the other would change every export or every scene, so
//! neither can; they share this file so that there is one place for randomness.

use std::f64::consts::PI;

/// One step of SplitMix64: advances `state` and returns the next 64 random bits.
///
/// Also a good 64-bit hash of `state`, which is how the synthetic scenes derive per-scene
/// seeds and lattice noise from it.
pub fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// SplitMix64: fast, well-mixed, reproducible. The stream of datasets and evaluations.
#[derive(Debug, Clone)]
pub struct Rng {
    state: u64,
}

impl Rng {
    /// A generator from a seed.
    pub fn new(seed: u64) -> Self {
        Self { state: seed }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        splitmix64(&mut self.state)
    }

    /// Uniform in `[0, 1)`.
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in `[lo, hi)` (`lo` if the range is empty).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        if hi <= lo { lo } else { lo + (hi - lo) * self.unit() }
    }

    /// Uniform integer in `0..n` (`n > 0`).
    pub fn below(&mut self, n: usize) -> usize {
        (((self.next_u64() >> 11) as u128 * n as u128) >> 53) as usize
    }
}

/// xoshiro256** seeded through SplitMix64: small, fast and fixed forever. The stream of the
/// synthetic scenes (see the module docs for why it is not [`Rng`]).
#[derive(Debug, Clone)]
pub struct Xoshiro256 {
    s: [u64; 4],
    /// The second value of the last Box–Muller pair.
    spare: Option<f64>,
}

impl Xoshiro256 {
    /// A generator from a seed (the state is four SplitMix64 outputs of it).
    pub fn new(seed: u64) -> Self {
        let mut st = seed;
        let s = [splitmix64(&mut st), splitmix64(&mut st), splitmix64(&mut st), splitmix64(&mut st)];
        Self { s, spare: None }
    }

    /// Stream `index` of `seed`: e.g. one per image row, so that rows can be drawn in
    /// parallel and still give the same image.
    pub fn stream(seed: u64, index: usize) -> Self {
        Self::new(seed ^ (index as u64 + 1).wrapping_mul(0xA24B_AED4_963E_E407))
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let result = s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// Uniform in `[0, 1)`.
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in `[lo, hi)` for `lo < hi`. Unlike [`Rng::range`] it always draws, so an
    /// empty range does not shift the stream.
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// Uniform integer in `lo..=hi` (`lo`, without drawing, if `hi <= lo`).
    pub fn int(&mut self, lo: usize, hi: usize) -> usize {
        if hi <= lo {
            return lo;
        }
        let n = (hi - lo + 1) as u64;
        lo + ((self.next_u64() as u128 * n as u128) >> 64) as usize
    }

    /// `true` with probability `p`.
    pub fn chance(&mut self, p: f64) -> bool {
        self.unit() < p
    }

    /// Standard normal (Box–Muller, both values of a pair used).
    pub fn normal(&mut self) -> f64 {
        if let Some(v) = self.spare.take() {
            return v;
        }
        let u1 = 1.0 - self.unit();
        let u2 = self.unit();
        let r = (-2.0 * u1.ln()).sqrt();
        let (sin, cos) = (2.0 * PI * u2).sin_cos();
        self.spare = Some(r * sin);
        r * cos
    }

    /// An independent stream, so that changing one stage does not shift another.
    pub fn fork(&mut self) -> Xoshiro256 {
        Xoshiro256::new(self.next_u64())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // The values below pin both streams (computed independently of this code); if one of
    // these tests fails, every dataset export or every synthetic scene has changed.

    #[test]
    fn splitmix_stream_is_fixed() {
        let mut r = Rng::new(7);
        let got: Vec<u64> = (0..3).map(|_| r.next_u64()).collect();
        assert_eq!(got, [0x63cb_e1e4_5932_0dd7, 0x044c_3cd7_f43c_661c, 0xe698_4080_bab1_2a02]);
        let mut r = Rng::new(3);
        for _ in 0..1000 {
            assert!((0.0..1.0).contains(&r.unit()));
            assert!(r.below(5) < 5);
            assert_eq!(r.range(2.0, 2.0), 2.0);
        }
    }

    #[test]
    fn xoshiro_stream_is_fixed() {
        let mut r = Xoshiro256::new(1);
        let got: Vec<u64> = (0..3).map(|_| r.next_u64()).collect();
        assert_eq!(got, [0xb3f2_af6d_0fc7_10c5, 0x853b_5596_4736_4cea, 0x92f8_9756_082a_4514]);
        let mut r = Xoshiro256::new(7);
        for _ in 0..1000 {
            let v = r.int(3, 5);
            assert!((3..=5).contains(&v));
            assert!((0.0..1.0).contains(&r.unit()));
        }
        assert_eq!(r.int(4, 4), 4);
    }

    #[test]
    fn xoshiro_normal_uses_both_values_of_a_pair() {
        let mut a = Xoshiro256::new(9);
        let mut b = a.clone();
        let (x, y) = (a.normal(), a.normal());
        // One pair costs two draws: the third normal starts where two `unit`s leave off.
        b.unit();
        b.unit();
        assert_eq!(a.next_u64(), b.next_u64());
        assert!(x.is_finite() && y.is_finite() && x != y);
    }
}
