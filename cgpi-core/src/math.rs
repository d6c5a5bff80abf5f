//! Deterministic transcendentals: `tanh`, `exp` and `log` of an `f32`.
//!
//! Owns: the three functions the method needs (`docs/METHOD.md` §1: the reranker's
//! `tanh`, the softmax's `exp` and `log`), written only with IEEE 754 `+ - * /`,
//! comparisons, integer conversions and bit manipulation. No `mul_add`, no
//! table, no call into `libm` or the platform: Rust neither fuses nor
//! reorders float operations, so each function returns the same bits on
//! x86-64, AArch64 and the Cortex-M4F, in every build profile. Changing any
//! operation here changes the numerics: bump [`crate::NUMERICS_VERSION`].
//! Must not touch: anything else; these are pure functions.
//!
//! # Accuracy (against an `f64` reference, over the whole `f32` range)
//!
//! Measured by `tests/math.rs` (a sweep of every 127th bit pattern of each
//! sign, plus the edges), as an error in units in the last place (ulp) of
//! the correctly rounded `f32` result:
//!
//! | function | algorithm | max error |
//! |---|---|---|
//! | [`exp`] | Cody–Waite reduction by `ln 2`, fdlibm's rational kernel, exact scaling by `2^k` | 1 ulp (0.90 measured, subnormal results included) |
//! | [`log`] | fdlibm's reduction to `[sqrt(2)/2, sqrt(2)]` and `log(1+f) = 2 atanh(f/(2+f))` kernel | 1 ulp (0.83 measured) |
//! | [`tanh`] | odd rational `x P(x^2) / Q(x^2)` of degree 13/6 on `[-7.905, 7.905]`, `±1` beyond, `x` below `4e-4` | 7 ulp (6.87 at 5.97), absolute error below `4.2e-7` everywhere |
//!
//! Edges: `exp(NaN) = NaN`, `exp(-inf) = 0`, `exp(+inf) = +inf`, `exp(x) = +inf`
//! for `x >= 88.72284`, `exp(x) = 0` for `x <= -103.97208`; `log(NaN) = NaN`,
//! `log(x < 0) = NaN`, `log(±0) = -inf`, `log(+inf) = +inf`, subnormals exact
//! in the reduction; `tanh(NaN) = NaN`, `tanh(±inf) = ±1`, `tanh(±0) = ±0`,
//! `tanh(subnormal) = subnormal` (the same value).

/// `ln 2` split so that `k * LN2_HI` is exact for `|k| < 2^9` (fdlibm).
const EXP_LN2_HI: f32 = f32::from_bits(0x3f31_7200);
const EXP_LN2_LO: f32 = f32::from_bits(0x35bf_be8e);
const INV_LN2: f32 = f32::from_bits(0x3fb8_aa3b);
/// fdlibm `expf` kernel: `|x (e^x + 1) / (e^x - 1) - p(x)| < 2^-27.74` on `[-0.3457, 0.3457]`.
const EXP_P1: f32 = f32::from_bits(0x3e2a_aa8f);
const EXP_P2: f32 = f32::from_bits(0xbb35_5215);

/// `|x|`'s bits where [`exp_kernel`] is the answer: `2^-14 < |x| < 86`.
const EXP_KERNEL_LO: u32 = 0x3900_0001;
const EXP_KERNEL_END: u32 = 0x42ac_0000; // 86.0

/// Which form [`exp`] takes: on the Cortex-M (and the other 32-bit cores)
/// one integer range test, then [`exp_kernel`] without a branch, the rest
/// out of line; with vector units (x86-64, AArch64) [`exp_full`] as it is,
/// which the compiler vectorises over a chunk. The same bits (unit-tested).
const EXP_BY_RANGE_TEST: bool = !TANH_BY_SELECTION;

/// `e^x`.
#[inline]
pub fn exp(x: f32) -> f32 {
    if !EXP_BY_RANGE_TEST {
        exp_full(x)
    } else if exp_in_kernel_range(x) {
        exp_kernel(x)
    } else {
        exp_outside(x)
    }
}

/// `(e^a, e^b)`, the bits of [`exp`]: on the Cortex-M one test for both,
/// then both kernels, two independent chains for the processor to overlap
/// (each kernel alone is one dependent chain, stalling on itself).
#[inline]
pub fn exp2(a: f32, b: f32) -> (f32, f32) {
    if EXP_BY_RANGE_TEST && exp_in_kernel_range(a) & exp_in_kernel_range(b) {
        (exp_kernel(a), exp_kernel(b))
    } else {
        (exp(a), exp(b))
    }
}

/// `2^-14 < |x| < 86` (false for NaN), on the bits.
#[inline(always)]
fn exp_in_kernel_range(x: f32) -> bool {
    (x.to_bits() << 1).wrapping_sub(EXP_KERNEL_LO << 1) < (EXP_KERNEL_END - EXP_KERNEL_LO) << 1
}

#[cold]
#[inline(never)]
fn exp_outside(x: f32) -> f32 {
    exp_full(x)
}

/// [`exp_full`] for `2^-14 < |x| < 86`, the same bits with its branches
/// made selections: there no edge applies, the reduction's `k` is chosen
/// from the same three cases (`k = 0` gives `hi = x - 0 = x` and
/// `lo = 0 * ln2_lo = +0`, [`exp_full`]'s `(0, x, 0.0)`), and `|k| <= 124`
/// needs no care in the scaling.
#[inline(always)]
fn exp_kernel(x: f32) -> f32 {
    let bits = x.to_bits();
    let abs = bits & 0x7fff_ffff;
    // `t - 0.5` for negative `x` is `t + (-0.5)`: `0.5` with `x`'s sign.
    let half = f32::from_bits(0x3f00_0000 | (bits & 0x8000_0000));
    let rounded = (INV_LN2 * x + half) as i32;
    let one = ((bits as i32) >> 31) | 1; // -1 or 1, the sign of `x`
    let k = if abs > 0x3f85_1592 {
        rounded
    } else if abs > 0x3eb1_7218 {
        one
    } else {
        0
    };
    let kf = k as f32;
    let hi = x - kf * EXP_LN2_HI;
    let lo = kf * EXP_LN2_LO;
    let r = hi - lo;
    let rr = r * r;
    let c = r - rr * (EXP_P1 + rr * EXP_P2);
    let y = 1.0 + (((r * c) / (2.0 - c) - lo) + hi);
    y * pow2(k)
}

/// `e^x`, every input: the edges, then the reduction and the kernel.
#[inline]
fn exp_full(x: f32) -> f32 {
    let bits = x.to_bits();
    let negative = bits >> 31 != 0;
    let abs = bits & 0x7fff_ffff;
    if abs > 0x7f80_0000 {
        return x; // NaN
    }
    if abs >= 0x42ae_ac50 {
        // |x| >= 87.33655: overflow, underflow, or a (sub)normal edge result.
        if !negative && abs >= 0x42b1_7218 {
            return f32::INFINITY; // x >= 88.72284 (ln f32::MAX = 88.7228391)
        }
        if negative && abs >= 0x42cf_f1b5 {
            return 0.0; // x <= -103.97208: below half the smallest subnormal
        }
    }
    let (k, hi, lo) = if abs > 0x3eb1_7218 {
        // |x| > ln(2)/2: x = k ln 2 + r with |r| <= ln(2)/2.
        let k: i32 = if abs > 0x3f85_1592 {
            let t = INV_LN2 * x;
            // Round half away from zero; `as` truncates towards zero.
            if negative {
                (t - 0.5) as i32
            } else {
                (t + 0.5) as i32
            }
        } else if negative {
            -1
        } else {
            1
        };
        let kf = k as f32;
        (k, x - kf * EXP_LN2_HI, kf * EXP_LN2_LO)
    } else if abs > 0x3900_0000 {
        (0, x, 0.0)
    } else {
        // |x| <= 2^-14: e^x = 1 + x to within half an ulp.
        return 1.0 + x;
    };
    let r = hi - lo;
    let rr = r * r;
    let c = r - rr * (EXP_P1 + rr * EXP_P2);
    let y = 1.0 + (((r * c) / (2.0 - c) - lo) + hi);
    scale_by_pow2(y, k)
}

/// `y * 2^k` for `y` in `[0.5, 2]` and `k` in `[-150, 128]`, with a single rounding.
fn scale_by_pow2(y: f32, k: i32) -> f32 {
    if k > 127 {
        pow2(k - 1) * (y * 2.0)
    } else if k < -125 {
        // Exact into the normal range, then one rounding into the subnormals.
        (y * pow2(k + 100)) * pow2(-100)
    } else {
        y * pow2(k)
    }
}

/// `2^k` for `k` in `[-126, 127]`, built from its bits.
fn pow2(k: i32) -> f32 {
    f32::from_bits(((k + 127) as u32) << 23)
}

const LOG_LN2_HI: f32 = f32::from_bits(0x3f31_7180);
const LOG_LN2_LO: f32 = f32::from_bits(0x3717_f7d1);
/// fdlibm `logf` kernel: `|(log(1+s) - log(1-s))/s - Lg(s)| < 2^-34.24`.
const LG1: f32 = f32::from_bits(0x3f2a_aaaa);
const LG2: f32 = f32::from_bits(0x3ecc_ce13);
const LG3: f32 = f32::from_bits(0x3e91_e9ee);
const LG4: f32 = f32::from_bits(0x3e78_9e26);

/// `ln x`.
#[cfg_attr(target_arch = "x86_64", inline(always))] // into `isa::dispatch`
pub fn log(x: f32) -> f32 {
    let mut ix = x.to_bits();
    let mut k: i32 = 0;
    if ix < 0x0080_0000 || ix >> 31 != 0 {
        if ix << 1 == 0 {
            return f32::NEG_INFINITY; // ±0
        }
        if ix >> 31 != 0 {
            return f32::NAN; // x < 0, -inf, or a NaN with the sign bit
        }
        // Subnormal: scale into the normal range (exact).
        k -= 25;
        ix = (x * f32::from_bits(0x4c00_0000)).to_bits(); // x * 2^25
    } else if ix >= 0x7f80_0000 {
        return x; // +inf or NaN
    } else if ix == 0x3f80_0000 {
        return 0.0;
    }
    // x = 2^k (1 + f) with 1 + f in [sqrt(2)/2, sqrt(2)).
    ix = ix.wrapping_add(0x3f80_0000 - 0x3f35_04f3);
    k += (ix >> 23) as i32 - 0x7f;
    ix = (ix & 0x007f_ffff) + 0x3f35_04f3;
    let f = f32::from_bits(ix) - 1.0;
    let s = f / (2.0 + f);
    let z = s * s;
    let w = z * z;
    let t1 = w * (LG2 + w * LG4);
    let t2 = z * (LG1 + w * LG3);
    let r = t2 + t1;
    let hfsq = 0.5 * f * f;
    let dk = k as f32;
    (((s * (hfsq + r) + dk * LOG_LN2_LO) - hfsq) + f) + dk * LOG_LN2_HI
}

/// Beyond this, `tanh` is `±1` (the rational below reaches `1 - 2.7e-7` there).
const TANH_CLAMP: f32 = 7.905_311;
/// Below this, `tanh(x) = x` to within half an ulp (`x^3/3 < 2^-25 x`).
const TANH_TINY: f32 = 0.000_4;
// Odd rational minimax fit x P(x^2) / Q(x^2) on [-7.905, 7.905]
// (the coefficients of Eigen's `generic_fast_tanh_float`).
const TANH_A1: f32 = 4.893_524_6e-3;
const TANH_A3: f32 = 6.372_619_3e-4;
const TANH_A5: f32 = 1.485_722_4e-5;
const TANH_A7: f32 = 5.122_297e-8;
#[allow(clippy::excessive_precision)] // Eigen's literal, kept as published
const TANH_A9: f32 = -8.604_671_5e-11;
const TANH_A11: f32 = 2.000_188e-13;
const TANH_A13: f32 = -2.760_768_5e-16;
const TANH_B0: f32 = 4.893_525e-3;
const TANH_B2: f32 = 2.268_434_6e-3;
const TANH_B4: f32 = 1.185_347_1e-4;
const TANH_B6: f32 = 1.198_258_4e-6;

/// The rational `x P(x^2) / Q(x^2)` at `x` itself (unclamped).
#[inline(always)]
fn tanh_rational(x: f32) -> f32 {
    let x2 = x * x;
    let p = ((((((TANH_A13 * x2 + TANH_A11) * x2 + TANH_A9) * x2 + TANH_A7) * x2 + TANH_A5) * x2
        + TANH_A3)
        * x2
        + TANH_A1)
        * x;
    let q = ((TANH_B6 * x2 + TANH_B4) * x2 + TANH_B2) * x2 + TANH_B0;
    p / q
}

/// `tanh x` from the rational `t` at `x`, by selection (no branch: the
/// form that vectorises).
#[inline(always)]
fn tanh_select(x: f32, t: f32) -> f32 {
    // NaN fails every comparison and returns `t`, a NaN computed from `x`.
    let a = libm::fabsf(x);
    let saturated = if x < 0.0 { -1.0 } else { 1.0 };
    // |x| < 4e-4 keeps ±0 and subnormals exact.
    let r = if a < TANH_TINY { x } else { t };
    if a > TANH_CLAMP {
        saturated
    } else {
        r
    }
}

/// `|x|`'s bits for the range test of [`tanh_branch`].
const TANH_TINY_BITS: u32 = TANH_TINY.to_bits();
const TANH_CLAMP_BITS: u32 = TANH_CLAMP.to_bits();

/// `tanh x` from the rational `t` at `x`, the same bits as [`tanh_select`]
/// with one integer range test on the common path (for a scalar FPU, where
/// each floating-point selection is a compare, a flag transfer and a
/// conditional move): `TANH_TINY <= |x| <= TANH_CLAMP` is `t`; the rest
/// (tiny, saturated, NaN) is out of line.
#[inline(always)]
fn tanh_branch(x: f32, t: f32) -> f32 {
    if tanh_in_range(x) {
        t
    } else {
        tanh_outside(x, t)
    }
}

/// `TANH_TINY <= |x| <= TANH_CLAMP` (false for NaN), on the bits.
#[inline(always)]
fn tanh_in_range(x: f32) -> bool {
    // The bits shifted left by one drop the sign: `2 |x|` in the bits'
    // order, and one shifted-operand addition and a compare test the range.
    (x.to_bits() << 1).wrapping_sub(TANH_TINY_BITS << 1) <= (TANH_CLAMP_BITS - TANH_TINY_BITS) << 1
}

#[cold]
#[inline(never)]
fn tanh_outside(x: f32, t: f32) -> f32 {
    tanh_select(x, t)
}

/// Which of the two selections [`tanh`] uses: with vector units (x86-64,
/// AArch64) the branch-free one, which vectorises; on the Cortex-M (and
/// the other 32-bit cores) the range test. The same bits (unit-tested).
const TANH_BY_SELECTION: bool = cfg!(any(target_arch = "x86_64", target_arch = "aarch64"));

/// `tanh x`.
///
/// The rational is evaluated at `x` itself and then discarded where it is
/// not the answer (`|x|` beyond the clamp: `±1`; tiny: `x`), so the result
/// has the bits of evaluating it at the clamped argument, and the
/// arithmetic is one straight line before the selection, so the compiler
/// can interleave two `tanh`s ([`tanh2`], `docs/CYCLES.md`).
#[inline]
pub fn tanh(x: f32) -> f32 {
    let t = tanh_rational(x);
    if TANH_BY_SELECTION {
        tanh_select(x, t)
    } else {
        tanh_branch(x, t)
    }
}

/// `(tanh a, tanh b)`, the bits of [`tanh`]: both rationals before either
/// selection, two independent chains for the processor to overlap.
#[inline]
pub fn tanh2(a: f32, b: f32) -> (f32, f32) {
    let (ta, tb) = (tanh_rational(a), tanh_rational(b));
    if TANH_BY_SELECTION {
        (tanh_select(a, ta), tanh_select(b, tb))
    } else if tanh_in_range(a) & tanh_in_range(b) {
        // One test for both, after both rationals (a test between them
        // would let the compiler move the second chain after it).
        (ta, tb)
    } else {
        tanh2_outside(a, ta, b, tb)
    }
}

/// `x = tanh x` for each element, two at a time ([`tanh2`]).
#[inline(always)]
pub fn tanh_slice(xs: &mut [f32]) {
    let mut pairs = xs.chunks_exact_mut(2);
    for p in &mut pairs {
        if let [a, b] = p {
            (*a, *b) = tanh2(*a, *b);
        }
    }
    for x in pairs.into_remainder() {
        *x = tanh(*x);
    }
}

#[cold]
#[inline(never)]
fn tanh2_outside(a: f32, ta: f32, b: f32, tb: f32) -> (f32, f32) {
    (tanh_select(a, ta), tanh_select(b, tb))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Numerics version 2's `tanh` as first written: clamp, the rational at
    /// the clamped argument, then the selection. [`tanh`] evaluates the
    /// rational at `x` and selects afterwards (branch-free); the bits must
    /// be these.
    #[allow(clippy::manual_clamp)]
    fn tanh_clamped_first(x: f32) -> f32 {
        let c = if x > TANH_CLAMP {
            TANH_CLAMP
        } else if x < -TANH_CLAMP {
            -TANH_CLAMP
        } else {
            x
        };
        let x2 = c * c;
        let p = ((((((TANH_A13 * x2 + TANH_A11) * x2 + TANH_A9) * x2 + TANH_A7) * x2 + TANH_A5)
            * x2
            + TANH_A3)
            * x2
            + TANH_A1)
            * c;
        let q = ((TANH_B6 * x2 + TANH_B4) * x2 + TANH_B2) * x2 + TANH_B0;
        let t = p / q;
        if x > TANH_CLAMP {
            1.0
        } else if x < -TANH_CLAMP {
            -1.0
        } else if c > -TANH_TINY && c < TANH_TINY {
            x
        } else {
            t
        }
    }

    #[test]
    fn tanh_has_the_bits_of_the_clamped_rational() {
        let near = |c: f32| {
            (0..64u32).flat_map(move |d| {
                [
                    f32::from_bits(c.to_bits() - d),
                    f32::from_bits(c.to_bits() + d),
                ]
            })
        };
        let edges = [0.0f32, f32::MIN_POSITIVE, f32::MAX, f32::INFINITY, f32::NAN]
            .into_iter()
            .chain(near(TANH_CLAMP))
            .chain(near(TANH_TINY));
        let sweep = (0..0x7f80_0000u32).step_by(4099).map(f32::from_bits);
        let mut checked = 0;
        for x in edges.chain(sweep).flat_map(|x| [x, -x]) {
            let want = tanh_clamped_first(x).to_bits();
            let t = tanh_rational(x);
            // Both selections (each target compiles one into `tanh`).
            assert_eq!(tanh_select(x, t).to_bits(), want, "{x:e}");
            assert_eq!(tanh_branch(x, t).to_bits(), want, "{x:e}");
            assert_eq!(tanh(x).to_bits(), want, "{x:e}");
            let (a, b) = tanh2(x, -x);
            assert_eq!(
                (a.to_bits(), b.to_bits()),
                (want, tanh_clamped_first(-x).to_bits())
            );
            checked += 1;
        }
        assert!(checked > 1_000_000);
    }

    /// Both forms of [`exp`] over `bits`, each sign: the Cortex-M's range
    /// test with [`exp_kernel`] and the edges out of line, against
    /// [`exp_full`] (what x86-64 and AArch64 compile).
    fn exp_forms_agree(bits: impl Iterator<Item = u32>) -> usize {
        let mut checked = 0;
        for x in bits.map(f32::from_bits).flat_map(|x| [x, -x]) {
            let want = exp_full(x).to_bits();
            let got = if exp_in_kernel_range(x) {
                exp_kernel(x)
            } else {
                exp_outside(x)
            };
            assert_eq!(got.to_bits(), want, "{x:e}");
            assert_eq!(exp(x).to_bits(), want, "{x:e}");
            let (a, b) = exp2(x, -x);
            assert_eq!((a.to_bits(), b.to_bits()), (want, exp_full(-x).to_bits()));
            checked += 1;
        }
        checked
    }

    #[test]
    fn exp_kernel_has_the_bits_of_the_full_exp() {
        // 64 patterns either side of each threshold of both forms.
        let edges = [
            0x3900_0000u32,
            0x3eb1_7218,
            0x3f85_1592,
            EXP_KERNEL_END,
            0x42ae_ac50,
        ]
        .into_iter()
        .flat_map(|c| (c - 64)..(c + 64));
        let specials = [0u32, 1, 0x0080_0000, 0x7f7f_ffff, 0x7f80_0000, 0x7fc0_0000];
        let sweep = (0..0x7f80_0000u32).step_by(1021);
        assert!(exp_forms_agree(edges.chain(specials).chain(sweep)) > 4_000_000);
    }

    /// Every pattern (`cargo test --release -p cgpi-core --lib exp_kernel --
    /// --ignored`, 26 s measured).
    #[test]
    #[ignore]
    fn exp_kernel_has_the_bits_of_the_full_exp_everywhere() {
        assert_eq!(exp_forms_agree(0..=0x7fff_ffffu32), 1 << 32);
    }
}
