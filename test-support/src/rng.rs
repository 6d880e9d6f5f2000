//! Seeded pseudo-random streams for tests.
//!
//! Every generator here produces a sequence of 64-bit words `s_1, s_2, …` from a seed
//! `s_0`; from each word the common methods derive
//!
//! ```text
//! uniform = (s ≫ 11) / 2⁵³            ∈ [0, 1)   (the top 53 bits, exact in f64)
//! range(lo, hi) = lo + (hi − lo) · uniform
//! chance(p) = uniform < p
//! pick(of) = of[s mod len(of)]
//! ```
//!
//! The three generators are the ones the tests were written with (their seeds and cases were
//! chosen with them, so each keeps its own):
//!
//! * [`XorShift64`]: Marsaglia's xorshift64 with shifts (13, 7, 17),
//!   `s ← s ⊕ (s ≪ 13); s ← s ⊕ (s ≫ 7); s ← s ⊕ (s ≪ 17)`; the word is the new state.
//!   The seed 0 is a fixed point (every word 0).
//! * [`Lcg64`]: Knuth's MMIX linear congruential generator,
//!   `s ← 6364136223846793005 · s + 1442695040888963407 (mod 2⁶⁴)`; the word is the new
//!   state.
//! * [`SplitMix64`]: Steele, Lea and Flood's SplitMix64 (the seeding generator of
//!   xoshiro): `s ← s + 0x9e3779b97f4a7c15`, word `z = mix(s)` with
//!   `z ← (z ⊕ (z ≫ 30)) · 0xbf58476d1ce4e5b9; z ← (z ⊕ (z ≫ 27)) · 0x94d049bb133111eb;
//!   z ← z ⊕ (z ≫ 31)` (all mod 2⁶⁴).

/// `2⁵³`: the number of distinct values of [`XorShift64::uniform`] and its siblings.
const TWO_POW_53: f64 = (1u64 << 53) as f64;

/// The methods every generator derives from its `next_u64`.
macro_rules! derived_methods {
    () => {
        /// Uniform in `[0, 1)`: the top 53 bits of the next word over `2⁵³`.
        pub fn uniform(&mut self) -> f64 {
            (self.next_u64() >> 11) as f64 / TWO_POW_53
        }

        /// Uniform in `[lo, hi)`: `lo + (hi − lo) · uniform`.
        pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * self.uniform()
        }

        /// `n` draws of [`Self::range`]`(lo, hi)`.
        pub fn vec(&mut self, n: usize, lo: f64, hi: f64) -> Vec<f64> {
            (0..n).map(|_| self.range(lo, hi)).collect()
        }

        /// `true` with probability `p` (`uniform < p`).
        pub fn chance(&mut self, p: f64) -> bool {
            self.uniform() < p
        }

        /// One element of `of`, the next word modulo its length.
        ///
        /// # Panics
        /// On an empty slice (a test's own mistake).
        pub fn pick<T: Copy>(&mut self, of: &[T]) -> T {
            of[(self.next_u64() % of.len() as u64) as usize]
        }
    };
}

/// Marsaglia's xorshift64 (shifts 13, 7, 17); the tuple field is the state (seed ≠ 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct XorShift64(pub u64);

impl XorShift64 {
    /// The next word: `s ← s ⊕ (s ≪ 13); s ← s ⊕ (s ≫ 7); s ← s ⊕ (s ≪ 17)`, returns `s`.
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }

    derived_methods!();
}

/// Knuth's MMIX LCG; the tuple field is the state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Lcg64(pub u64);

impl Lcg64 {
    /// Multiplier `a` of `s ← a s + c (mod 2⁶⁴)`.
    pub const MULTIPLIER: u64 = 6_364_136_223_846_793_005;
    /// Increment `c` of `s ← a s + c (mod 2⁶⁴)`.
    pub const INCREMENT: u64 = 1_442_695_040_888_963_407;

    /// The next word: `s ← a s + c (mod 2⁶⁴)`, returns `s`.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(Self::MULTIPLIER)
            .wrapping_add(Self::INCREMENT);
        self.0
    }

    derived_methods!();
}

/// SplitMix64; the tuple field is the state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    /// The state's increment, `⌊2⁶⁴/φ⌋` rounded to odd.
    pub const GAMMA: u64 = 0x9e37_79b9_7f4a_7c15;

    /// The next word: `s ← s + γ`, then the finaliser `mix(s)` of the module docs.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(Self::GAMMA);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    derived_methods!();
}

#[cfg(test)]
mod tests {
    use super::*;

    // The expected words were computed independently, with Python's unbounded integers:
    //
    //   M = 2**64
    //   def xorshift(s):  s ^= (s << 13) % M; s ^= s >> 7; s ^= (s << 17) % M; return s
    //   def lcg(s):       return (6364136223846793005 * s + 1442695040888963407) % M
    //   def splitmix(s):  s = (s + 0x9e3779b97f4a7c15) % M; z = s
    //                     z = ((z ^ (z >> 30)) * 0xbf58476d1ce4e5b9) % M
    //                     z = ((z ^ (z >> 27)) * 0x94d049bb133111eb) % M
    //                     return s, z ^ (z >> 31)

    const XORSHIFT_SEED_1: [u64; 4] = [
        1_082_269_761,
        1_152_992_998_833_853_505,
        11_177_516_664_432_764_457,
        17_678_023_832_001_937_445,
    ];
    const LCG_SEED_0: [u64; 4] = [
        1_442_695_040_888_963_407,
        1_876_011_003_808_476_466,
        11_166_244_414_315_200_793,
        7_401_132_627_792_533_940,
    ];
    // The first is also the published first output of SplitMix64 from seed 0,
    // 0xe220a8397b1dcdaf.
    const SPLITMIX_SEED_0: [u64; 4] = [
        16_294_208_416_658_607_535,
        7_960_286_522_194_355_700,
        487_617_019_471_545_679,
        17_909_611_376_780_542_444,
    ];

    #[test]
    fn xorshift64_matches_reference_words() {
        let mut r = XorShift64(1);
        let words: Vec<u64> = (0..4).map(|_| r.next_u64()).collect();
        assert_eq!(words, XORSHIFT_SEED_1);
    }

    #[test]
    fn lcg64_matches_reference_words() {
        let mut r = Lcg64(0);
        let words: Vec<u64> = (0..4).map(|_| r.next_u64()).collect();
        assert_eq!(words, LCG_SEED_0);
    }

    #[test]
    fn splitmix64_matches_reference_words() {
        let mut r = SplitMix64(0);
        let words: Vec<u64> = (0..4).map(|_| r.next_u64()).collect();
        assert_eq!(words, SPLITMIX_SEED_0);
    }

    #[test]
    fn uniform_is_the_top_53_bits_and_range_scales_it() {
        let word = XorShift64(1).next_u64();
        let u = XorShift64(1).uniform();
        assert_eq!(u.to_bits(), ((word >> 11) as f64 / TWO_POW_53).to_bits());
        assert!((0.0..1.0).contains(&u));
        let v = XorShift64(1).range(-2.0, 6.0);
        assert_eq!(v.to_bits(), (-2.0 + 8.0 * u).to_bits());
        // The largest word maps below 1, the smallest to 0.
        assert!((u64::MAX >> 11) as f64 / TWO_POW_53 < 1.0);
    }

    #[test]
    fn pick_and_chance_follow_the_words() {
        let word = SplitMix64(5).next_u64();
        let of = [10, 20, 30, 40, 50, 60, 70];
        assert_eq!(SplitMix64(5).pick(&of), of[(word % 7) as usize]);
        let u = Lcg64(9).uniform();
        assert!(Lcg64(9).chance(u + 1e-12));
        assert!(!Lcg64(9).chance(u));
    }
}
