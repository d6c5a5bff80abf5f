//! The deterministic transcendentals against an `f64` reference (the
//! platform's `f64` functions, correctly rounded to well below an `f32`
//! ulp), over the whole `f32` range: a dense sweep of bit patterns of both
//! signs plus the edges. The bounds are the ones `cgpi_core::math` states.

use cgpi_core::math::{exp, log, tanh};

/// Error of `got` against the exact value `want`, in ulps of `want` rounded to f32
/// (the ulp of the smallest subnormal below the normal range).
fn ulps(got: f32, want: f64) -> f64 {
    let w = want as f32;
    let ulp = if w.is_infinite() {
        f32::MAX as f64 - f32::from_bits(f32::MAX.to_bits() - 1) as f64
    } else {
        let a = w.abs();
        let next = f32::from_bits(a.to_bits() + 1);
        next as f64 - a as f64
    };
    if got.is_infinite() || w.is_infinite() {
        return if got == w { 0.0 } else { f64::INFINITY };
    }
    (got as f64 - want).abs() / ulp
}

/// Every `stride`-th non-negative finite bit pattern, both signs, plus the last one.
fn sweep(stride: u32) -> impl Iterator<Item = f32> {
    (0..0x7f80_0000u32)
        .step_by(stride as usize)
        .chain([0x7f7f_ffff])
        .flat_map(|b| [f32::from_bits(b), -f32::from_bits(b)])
}

const STRIDE: u32 = 127;

#[test]
fn exp_within_one_ulp() {
    let mut worst = (0.0f64, 0.0f32);
    for x in sweep(STRIDE) {
        let want = (x as f64).exp();
        let e = ulps(exp(x), want);
        if e > worst.0 {
            worst = (e, x);
        }
    }
    println!("exp: max {} ulp at {:e}", worst.0, worst.1);
    assert!(worst.0 <= 1.0, "exp: {} ulp at {:e}", worst.0, worst.1);
}

#[test]
fn exp_edges() {
    assert!(exp(f32::NAN).is_nan());
    assert_eq!(exp(f32::INFINITY), f32::INFINITY);
    assert_eq!(exp(f32::NEG_INFINITY).to_bits(), 0);
    assert_eq!(exp(0.0), 1.0);
    assert_eq!(exp(-0.0), 1.0);
    assert_eq!(exp(f32::from_bits(1)), 1.0);
    assert_eq!(exp(-f32::from_bits(1)), 1.0);
    // Overflow threshold: ln(f32::MAX) = 88.72283905...
    assert!(exp(f32::from_bits(0x42b1_7217)).is_finite());
    assert_eq!(exp(f32::from_bits(0x42b1_7218)), f32::INFINITY);
    assert_eq!(exp(f32::MAX), f32::INFINITY);
    // Underflow: results become subnormal below -87.33655, zero below -103.97208.
    let s = exp(-100.0);
    assert!(s > 0.0 && !s.is_normal());
    assert!(ulps(s, (-100.0f64).exp()) <= 1.0);
    assert_eq!(exp(-104.0), 0.0);
    assert_eq!(exp(f32::MIN), 0.0);
    assert!(ulps(exp(1.0), std::f64::consts::E) <= 0.5);
}

#[test]
fn log_within_one_ulp() {
    let mut worst = (0.0f64, 0.0f32);
    for x in sweep(STRIDE).filter(|x| *x > 0.0) {
        let want = (x as f64).ln();
        let e = ulps(log(x), want);
        if e > worst.0 {
            worst = (e, x);
        }
    }
    println!("log: max {} ulp at {:e}", worst.0, worst.1);
    assert!(worst.0 <= 1.0, "log: {} ulp at {:e}", worst.0, worst.1);
}

#[test]
fn log_edges() {
    assert!(log(f32::NAN).is_nan());
    assert!(log(-1.0).is_nan());
    assert!(log(f32::NEG_INFINITY).is_nan());
    assert!(log(-f32::from_bits(1)).is_nan());
    assert_eq!(log(0.0), f32::NEG_INFINITY);
    assert_eq!(log(-0.0), f32::NEG_INFINITY);
    assert_eq!(log(f32::INFINITY), f32::INFINITY);
    assert_eq!(log(1.0).to_bits(), 0);
    // Subnormals: ln(2^-149) = -149 ln 2.
    assert!(ulps(log(f32::from_bits(1)), -149.0 * std::f64::consts::LN_2) <= 0.5);
    for b in [1u32, 2, 3, 0x1234, 0x7f_ffff] {
        let x = f32::from_bits(b);
        assert!(ulps(log(x), (x as f64).ln()) <= 1.0, "{b:#x}");
    }
    assert!(ulps(log(f32::MAX), (f32::MAX as f64).ln()) <= 1.0);
    assert!(ulps(log(f32::MIN_POSITIVE), (f32::MIN_POSITIVE as f64).ln()) <= 1.0);
}

#[test]
fn tanh_within_stated_bounds() {
    let mut worst_ulp = (0.0f64, 0.0f32);
    let mut worst_abs = (0.0f64, 0.0f32);
    for x in sweep(STRIDE) {
        let want = (x as f64).tanh();
        let got = tanh(x);
        let e = ulps(got, want);
        if e > worst_ulp.0 {
            worst_ulp = (e, x);
        }
        let a = (got as f64 - want).abs();
        if a > worst_abs.0 {
            worst_abs = (a, x);
        }
        assert!(got.abs() <= 1.0);
    }
    println!(
        "tanh: max {} ulp at {:e}, max absolute {:e} at {:e}",
        worst_ulp.0, worst_ulp.1, worst_abs.0, worst_abs.1
    );
    assert!(
        worst_ulp.0 <= 7.0,
        "tanh: {} ulp at {:e}",
        worst_ulp.0,
        worst_ulp.1
    );
    assert!(
        worst_abs.0 < 4.2e-7,
        "tanh: {:e} at {:e}",
        worst_abs.0,
        worst_abs.1
    );
}

#[test]
fn tanh_edges() {
    assert!(tanh(f32::NAN).is_nan());
    assert_eq!(tanh(f32::INFINITY), 1.0);
    assert_eq!(tanh(f32::NEG_INFINITY), -1.0);
    assert_eq!(tanh(0.0).to_bits(), 0.0f32.to_bits());
    assert_eq!(tanh(-0.0).to_bits(), (-0.0f32).to_bits());
    for b in [1u32, 0x7f_ffff, 0x0080_0000] {
        let x = f32::from_bits(b);
        assert_eq!(tanh(x), x);
        assert_eq!(tanh(-x), -x);
    }
    // Saturation: ±1 beyond the clamp, below 1 just inside it.
    assert_eq!(tanh(7.95), 1.0);
    assert_eq!(tanh(-7.95), -1.0);
    assert_eq!(tanh(f32::MAX), 1.0);
    assert!(tanh(7.9) <= 1.0 && tanh(7.9) > 0.9999995);
    // Odd symmetry, bit for bit.
    for x in [0.001f32, 0.3, 1.0, 2.5, 7.0] {
        assert_eq!(tanh(-x).to_bits(), (-tanh(x)).to_bits());
    }
}
