//! Signed decision credit (`docs/METHOD.md` §2, paper Eq. 2–4).
//!
//! Owns: evidence normalisation, the movement-only reference `b`, the
//! movement signal in its four variants, the conservative STOP credit and
//! the clip. Must not touch: the reranker or the policy; credit is a
//! function of the frozen policy `pi0` and the evidence only.

use postcard::experimental::max_size::MaxSize;
use serde::{Deserialize, Serialize};

use crate::config::{EvidenceStats, SignalVariant};
use crate::step::{Candidate, CandidateKind, Evidence, K};

/// Which credit an executed action produced.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, MaxSize)]
#[serde(rename_all = "snake_case")]
pub enum CreditKind {
    /// Movement credit (`docs/METHOD.md` §2.3), gated by `movement_credit`.
    Movement,
    /// STOP credit (§2), gated by `stop_credit`.
    Stop,
}

/// `nrm(x)_k = (x_k - mu_k) / (sigma_k + eps)` (paper Eq. 3).
pub fn normalise(x: &Evidence, stats: &EvidenceStats) -> Evidence {
    let mut out = [0.0; K];
    for (((o, &x), &mu), &sigma) in out.iter_mut().zip(x).zip(&stats.mu).zip(&stats.sigma) {
        *o = (x - mu) / (sigma + stats.eps);
    }
    out
}

/// `mean_k x_k`, summed in view order.
pub fn view_mean(x: &Evidence) -> f32 {
    x.iter().fold(0.0f32, |s, &v| s + v) / K as f32
}

/// Movement reference `b_k = sum_{j in Move} pi0_mov(j) nrm(h_j)_k` with
/// `pi0_mov(j) = pi0_j / sum_{m in Move} pi0_m` (paper Eq. 4).
/// `None` when the step has no movement candidate.
pub fn movement_reference<const F: usize>(
    candidates: &[Candidate<F>],
    log_pi0: &[f32],
    stats: &EvidenceStats,
) -> Option<Evidence> {
    let moves = || {
        candidates
            .iter()
            .zip(log_pi0)
            .filter(|(c, _)| c.kind == CandidateKind::Move)
    };
    let mass = moves().fold(0.0f32, |s, (_, &lp)| s + crate::math::exp(lp));
    // No movement candidate: no reference.
    moves().next()?;
    let mut b = [0.0f32; K];
    for (c, &lp) in moves() {
        let w = crate::math::exp(lp) / mass;
        let h = normalise(&c.evidence, stats);
        for (bk, hk) in b.iter_mut().zip(h) {
            *bk += w * hk;
        }
    }
    Some(b)
}

/// The movement proposal signal `A` of the configured variant (`docs/METHOD.md` §2.3).
///
/// `hypothesis` is `nrm(h_a)`, `grounded` is `nrm(e)`, `reference` is `b`.
pub fn movement_signal(
    variant: SignalVariant,
    hypothesis: &Evidence,
    grounded: &Evidence,
    reference: &Evidence,
) -> f32 {
    let relative = |x: &Evidence| {
        let mut c = [0.0f32; K];
        for ((ck, &xk), &bk) in c.iter_mut().zip(x).zip(reference) {
            *ck = xk - bk;
        }
        view_mean(&c)
    };
    match variant {
        SignalVariant::AbsoluteHypothesis => view_mean(hypothesis),
        SignalVariant::GroundedEvidence => view_mean(grounded),
        SignalVariant::RelativeHypothesis => relative(hypothesis),
        SignalVariant::Cgpi => relative(grounded),
    }
}

/// Conservative STOP credit
/// `A_stop = kappa * mean_k (c_k - max_{j in Move} nrm(h_j)_k)`, with
/// `c = nrm(h_stop)`; 0 when there is no movement candidate (§2).
pub fn stop_credit<const F: usize>(
    candidates: &[Candidate<F>],
    stop_index: usize,
    kappa: f32,
    stats: &EvidenceStats,
) -> f32 {
    let Some(stop) = candidates.get(stop_index) else {
        return 0.0;
    };
    let c = normalise(&stop.evidence, stats);
    let mut best = [f32::NEG_INFINITY; K];
    let mut any_move = false;
    for m in candidates.iter().filter(|c| c.kind == CandidateKind::Move) {
        any_move = true;
        for (bk, hk) in best.iter_mut().zip(normalise(&m.evidence, stats)) {
            if hk > *bk {
                *bk = hk;
            }
        }
    }
    if !any_move {
        return 0.0;
    }
    let mut gap = [0.0f32; K];
    for ((g, ck), bk) in gap.iter_mut().zip(c).zip(best) {
        *g = ck - bk;
    }
    kappa * view_mean(&gap)
}

/// `Ahat = clip(A, -A_max, A_max)` (paper Eq. 5). NaN passes through
/// unchanged (and is then never proposed: the gate compares with `>=`).
pub fn clip(a: f32, a_max: f32) -> f32 {
    if a > a_max {
        a_max
    } else if a < -a_max {
        -a_max
    } else {
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::log_softmax;

    fn stats() -> EvidenceStats {
        EvidenceStats {
            mu: [1.0, 0.0, 0.0, 2.0],
            sigma: [2.0, 1.0, 0.5, 1.0],
            eps: 0.0,
        }
    }

    #[test]
    fn normalisation_by_hand() {
        let n = normalise(&[3.0, -1.0, 1.0, 2.0], &stats());
        assert_eq!(n, [1.0, -1.0, 2.0, 0.0]);
    }

    #[test]
    fn reference_and_credit_by_hand() {
        // Two moves with pi0 over {m0, m1, stop} = (0.5, 0.25, 0.25):
        // pi0_mov = (2/3, 1/3).
        let z = [libm::logf(0.5), libm::logf(0.25), libm::logf(0.25)];
        let mut lp = [0.0; 3];
        log_softmax(&z, &mut lp);
        let cands = [
            Candidate::<1>::movement(z[0], [0.0], [3.0, 0.0, 0.0, 2.0]), // nrm (1, 0, 0, 0)
            Candidate::<1>::movement(z[1], [0.0], [1.0, 3.0, 0.0, 2.0]), // nrm (0, 3, 0, 0)
            Candidate::<1>::stop(z[2], [0.0], [9.0, 9.0, 9.0, 9.0]),     // ignored
        ];
        let b = movement_reference(&cands, &lp, &stats()).unwrap_or([f32::NAN; 4]);
        let want = [2.0 / 3.0, 1.0, 0.0, 0.0];
        for (x, y) in b.iter().zip(want) {
            assert!((x - y).abs() < 1e-6, "{b:?}");
        }
        // Grounded e normalises to (1, 1, 1, 1): CGPI credit = mean(1/3, 0, 1, 1) = 7/12.
        let e = normalise(&[3.0, 1.0, 0.5, 3.0], &stats());
        let h = normalise(&cands[0].evidence, &stats());
        let a = movement_signal(SignalVariant::Cgpi, &h, &e, &b);
        assert!((a - 7.0 / 12.0).abs() < 1e-6);
        assert!((movement_signal(SignalVariant::GroundedEvidence, &h, &e, &b) - 1.0).abs() < 1e-6);
        assert!(
            (movement_signal(SignalVariant::AbsoluteHypothesis, &h, &e, &b) - 0.25).abs() < 1e-6
        );
        // Relative hypothesis: mean(1 - 2/3, -1, 0, 0) = -2/3 / 4 = -1/6.
        let rel = movement_signal(SignalVariant::RelativeHypothesis, &h, &e, &b);
        assert!((rel + 1.0 / 6.0).abs() < 1e-6);
    }

    #[test]
    fn stop_credit_by_hand() {
        let cands = [
            Candidate::<1>::movement(0.0, [0.0], [3.0, 0.0, 0.0, 2.0]), // nrm (1, 0, 0, 0)
            Candidate::<1>::movement(0.0, [0.0], [1.0, 3.0, 0.0, 2.0]), // nrm (0, 3, 0, 0)
            Candidate::<1>::stop(0.0, [0.0], [5.0, 1.0, 1.0, 4.0]),     // nrm (2, 1, 2, 2)
        ];
        // max over moves per view = (1, 3, 0, 0); gap = (1, -2, 2, 2); mean = 3/4.
        let a = stop_credit(&cands, 2, 0.5, &stats());
        assert!((a - 0.375).abs() < 1e-6);
        // No movement candidate: zero credit.
        assert_eq!(stop_credit(&cands[2..], 0, 0.5, &stats()), 0.0);
    }

    #[test]
    fn clip_bounds() {
        assert_eq!(clip(3.0, 2.0), 2.0);
        assert_eq!(clip(-3.0, 2.0), -2.0);
        assert_eq!(clip(0.5, 2.0), 0.5);
        assert!(clip(f32::NAN, 2.0).is_nan());
    }
}
