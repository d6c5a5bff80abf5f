//! The frozen policy `pi0`, the adapted policy `pit` and the drift `D`
//! (`method.md` §1, paper Eq. 1 and §2.3).
//!
//! Owns: max-subtracted log-softmax, the evaluation of the adapted policy of
//! one state under given parameters, and the drift.
//! Must not touch: adapter state; everything here is a pure function.

use nalgebra::SVector;

use crate::math;
use crate::reranker::{Forward, Params};

/// Max-subtracted log-softmax of `z` into `out` (same length; extra entries untouched).
pub fn log_softmax(z: &[f32], out: &mut [f32]) {
    let max = z
        .iter()
        .fold(f32::NEG_INFINITY, |m, &x| if x > m { x } else { m });
    let sum = z.iter().fold(0.0f32, |s, &x| s + math::exp(x - max));
    let lse = max + math::log(sum);
    for (o, &x) in out.iter_mut().zip(z) {
        *o = x - lse;
    }
}

/// `D = sum_j pit_j (log pit_j - log pi0_j)`, every candidate (STOP included).
/// A candidate with `pit_j = 0` contributes 0 (the limit of `p log p`).
pub fn drift(log_pit: &[f32], log_pi0: &[f32]) -> f32 {
    log_pit.iter().zip(log_pi0).fold(0.0f32, |d, (&lt, &l0)| {
        let p = math::exp(lt);
        if p > 0.0 {
            d + p * (lt - l0)
        } else {
            d
        }
    })
}

/// The adapted policy of one state under parameters `phi`, with the
/// activations the gradient needs. Entries `n..N` are unused.
#[derive(Clone, Copy, Debug)]
pub struct PolicyEval<const N: usize, const H: usize> {
    pub n: usize,
    /// `log pi0_j`.
    pub log_pi0: [f32; N],
    /// `zt_j = z0_j + alpha * tanh(r_j)`.
    pub logits: [f32; N],
    /// `log pit_j`.
    pub log_pit: [f32; N],
    /// `tanh(r_j)`.
    pub tanh_r: [f32; N],
    /// Reranker activations per candidate.
    pub forward: [Forward<H>; N],
    /// `D(phi; s)`.
    pub drift: f32,
}

impl<const N: usize, const H: usize> PolicyEval<N, H> {
    pub fn log_pi0(&self) -> &[f32] {
        self.log_pi0.get(..self.n).unwrap_or(&[])
    }
    pub fn logits(&self) -> &[f32] {
        self.logits.get(..self.n).unwrap_or(&[])
    }
    pub fn log_pit(&self) -> &[f32] {
        self.log_pit.get(..self.n).unwrap_or(&[])
    }
}

/// Evaluates `pi0`, `pit` and `D` for one state given as `(z0_j, f_j)` pairs
/// (at most `N`; extra pairs are ignored).
pub fn evaluate<'a, const N: usize, const F: usize, const H: usize>(
    params: &Params<F, H>,
    alpha: f32,
    candidates: impl Iterator<Item = (f32, &'a SVector<f32, F>)>,
) -> PolicyEval<N, H> {
    let mut base = [0.0f32; N];
    let mut ev = PolicyEval {
        n: 0,
        log_pi0: [0.0; N],
        logits: [0.0; N],
        log_pit: [0.0; N],
        tanh_r: [0.0; N],
        forward: [Forward {
            hidden: SVector::zeros(),
            r: 0.0,
        }; N],
        drift: 0.0,
    };
    for ((((z0, f), b), (zt, t)), fw) in candidates
        .zip(base.iter_mut())
        .zip(ev.logits.iter_mut().zip(ev.tanh_r.iter_mut()))
        .zip(ev.forward.iter_mut())
    {
        *fw = params.forward(f);
        *t = math::tanh(fw.r);
        *b = z0;
        // Paper Eq. 1.
        *zt = z0 + alpha * *t;
        ev.n += 1;
    }
    // `min(N)`: no more than N pairs were zipped; it lets the optimiser see
    // that the slices below are in bounds (panic-never build, issue 9).
    let n = ev.n.min(N);
    log_softmax(&base[..n], &mut ev.log_pi0[..n]);
    log_softmax(&ev.logits[..n], &mut ev.log_pit[..n]);
    ev.drift = drift(&ev.log_pit[..n], &ev.log_pi0[..n]);
    ev
}

/// `log pit(a | s)` only, without keeping activations (verification, §4).
pub fn log_prob<'a, const N: usize, const F: usize, const H: usize>(
    params: &Params<F, H>,
    alpha: f32,
    candidates: impl Iterator<Item = (f32, &'a SVector<f32, F>)>,
    action: usize,
) -> f32 {
    let mut logits = [0.0f32; N];
    let mut n = 0;
    for ((z0, f), zt) in candidates.zip(logits.iter_mut()) {
        *zt = z0 + alpha * math::tanh(params.forward(f).r);
        n += 1;
    }
    let n = n.min(N);
    let mut log_pit = [0.0f32; N];
    log_softmax(&logits[..n], &mut log_pit[..n]);
    log_pit.get(action).copied().unwrap_or(f32::NAN)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_softmax_by_hand() {
        // z = (0, ln 3): softmax = (1/4, 3/4).
        let z = [0.0, libm::logf(3.0)];
        let mut out = [0.0; 2];
        log_softmax(&z, &mut out);
        assert!((libm::expf(out[0]) - 0.25).abs() < 1e-6);
        assert!((libm::expf(out[1]) - 0.75).abs() < 1e-6);
        // Shift invariance and no overflow for huge logits.
        let z = [1000.0, 1000.0 + libm::logf(3.0)];
        let mut big = [0.0; 2];
        log_softmax(&z, &mut big);
        assert!((big[0] - out[0]).abs() < 1e-4 && big[0].is_finite());
    }

    #[test]
    fn drift_by_hand() {
        // KL((1/2,1/2) || (1/4,3/4)) = 1/2 ln 2 + 1/2 ln(2/3).
        let lt = [libm::logf(0.5), libm::logf(0.5)];
        let l0 = [libm::logf(0.25), libm::logf(0.75)];
        let expect = 0.5 * libm::logf(2.0) + 0.5 * libm::logf(2.0 / 3.0);
        assert!((drift(&lt, &l0) - expect).abs() < 1e-6);
        assert_eq!(drift(&l0, &l0), 0.0);
    }
}
