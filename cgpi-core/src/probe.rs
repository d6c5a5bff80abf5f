//! Operations on a reranker state outside the adapter's own loop: scoring a
//! step under given parameters (for instance the verified candidate `phi+`
//! that [`Adapter::observe_verified`](crate::Adapter::observe_verified)
//! hands back), the gradient of a loss on the adapted logits, and one
//! optimiser step. Simulators use them for the counterfactual rollouts of
//! `docs/METHOD.md` §7 and for baselines on the same reranker.
//!
//! Owns: a read-only view of one step's adapted policy ([`StepPolicy`]).
//! Must not touch: any adapter; everything here is a pure function of its
//! arguments, built from the same internal functions the adapter uses, so a
//! probe and the adapter agree bit for bit.

use crate::adapter::RetainedState;
use crate::config::Optimizer;
use crate::optim::optimizer_step;
use crate::policy::{evaluate, PolicyEval};
use crate::reranker::Params;
use crate::step::{validate_step, Candidate, DecideError};

/// The adapted policy of one step under given parameters (`docs/METHOD.md` §1,
/// paper Eq. 1), with the activations a gradient needs. Built by
/// [`Params::policy`].
#[derive(Clone, Copy, Debug)]
pub struct StepPolicy<const N: usize, const H: usize> {
    eval: PolicyEval<N, H>,
    alpha: f32,
}

impl<const F: usize, const H: usize> Params<F, H> {
    /// The adapted policy of the step `candidates` under these parameters
    /// and `alpha` (the same evaluation as [`Adapter::score`](crate::Adapter::score)).
    /// The candidates are validated as `decide` validates them.
    pub fn policy<const N: usize>(
        &self,
        alpha: f32,
        candidates: &[Candidate<F>],
    ) -> Result<StepPolicy<N, H>, DecideError> {
        validate_step::<N, F>(candidates)?;
        Ok(StepPolicy {
            eval: evaluate(
                self,
                alpha,
                candidates.iter().map(|c| (c.base_logit, &c.features)),
            ),
            alpha,
        })
    }
}

impl<const N: usize, const H: usize> StepPolicy<N, H> {
    /// `log pi0_j`, in candidate order.
    pub fn log_pi0(&self) -> &[f32] {
        self.eval.log_pi0()
    }

    /// `zt_j = z0_j + alpha tanh(r_phi(f_j))`, in candidate order.
    pub fn logits(&self) -> &[f32] {
        self.eval.logits()
    }

    /// `log pit_j`, in candidate order.
    pub fn log_pit(&self) -> &[f32] {
        self.eval.log_pit()
    }

    /// `D(phi; s)` (`docs/METHOD.md` §1).
    pub fn drift(&self) -> f32 {
        self.eval.drift
    }

    /// The gradient with respect to `phi` of `sum_j dz_j zt_j`: a loss's
    /// derivatives `dz_j = dL/dzt_j` back through `alpha tanh(r)` and the
    /// reranker. `params` and `candidates` must be the ones this policy was
    /// built from; entries beyond the step's length are ignored.
    pub fn logit_gradient<const F: usize>(
        &self,
        params: &Params<F, H>,
        candidates: &[Candidate<F>],
        dz: &[f32],
    ) -> Params<F, H> {
        let mut grad = Params::<F, H>::zeros();
        let ev = &self.eval;
        let steps = candidates
            .iter()
            .zip(dz)
            .zip(ev.tanh_r.iter().zip(&ev.forward))
            .take(ev.n);
        for ((c, &dz), (&t, fw)) in steps {
            let dr = dz * self.alpha * (1.0 - t * t);
            params.accumulate_gradient(&c.features, fw, dr, &mut grad);
        }
        grad
    }
}

impl<const F: usize, const H: usize> RetainedState<F, H> {
    /// One optimiser step from this state with gradient `grad`
    /// (`docs/METHOD.md` §3): `(phi+, omega+)`. Not checked for finiteness.
    pub fn step(&self, optimizer: &Optimizer, grad: &Params<F, H>) -> RetainedState<F, H> {
        let (params, optimizer) = optimizer_step(optimizer, &self.params, &self.optimizer, grad);
        RetainedState { params, optimizer }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::proposal;
    use crate::report::UpdateOutcome;
    use crate::rng::SplitMix64;
    use crate::step::Outcome;
    use crate::Adapter;

    /// Bit-for-bit equality of two states (parameters and optimiser).
    fn same<const F: usize, const H: usize>(
        a: &RetainedState<F, H>,
        b: &RetainedState<F, H>,
    ) -> bool {
        let eq = |x: &Params<F, H>, y: &Params<F, H>| {
            x.iter()
                .zip(y.iter())
                .all(|(p, q)| p.to_bits() == q.to_bits())
        };
        eq(&a.params, &b.params)
            && eq(&a.optimizer.m, &b.optimizer.m)
            && eq(&a.optimizer.v, &b.optimizer.v)
            && a.optimizer.step == b.optimizer.step
    }

    /// The candidate `observe_verified` hands back is the one the old
    /// recomputation path finds from the state before the step: the proposal
    /// gradient at the retained parameters and one optimiser step (`docs/METHOD.md`
    /// §3); it becomes the retained state exactly when the report says
    /// "retained", and nothing is handed back for a skipped proposal.
    #[test]
    fn observe_verified_hands_back_the_proposed_candidate() {
        const N: usize = 5;
        const F: usize = 3;
        let cfg = Config {
            warmup: 2,
            ..Config::default()
        };
        let mut adapter = Adapter::<N, F, 4, 8>::new(cfg).unwrap();
        let mut rng = SplitMix64::new(11);
        let (mut retained, mut rolled_back, mut skipped) = (0, 0, 0);
        for _ in 0..400 {
            let n = 2 + (rng.next_u64() % (N as u64 - 1)) as usize;
            let step: heapless::Vec<Candidate<F>, N> = (0..n)
                .map(|_| {
                    let f = core::array::from_fn(|_| rng.next_symmetric_f32(2.0));
                    let h = core::array::from_fn(|_| rng.next_symmetric_f32(1.5));
                    Candidate::movement(rng.next_symmetric_f32(2.0), f, h)
                })
                .collect();
            let before = *adapter.retained();
            adapter.decide(&step).unwrap();
            let action = (rng.next_u64() % n as u64) as usize;
            let e = core::array::from_fn(|_| rng.next_symmetric_f32(2.0));
            let (report, candidate) = adapter
                .observe_verified(&Outcome::moved(action as u8, e))
                .unwrap();
            // The old path, from the state before the step.
            let ev: PolicyEval<N, 4> = evaluate(
                &before.params,
                cfg.alpha,
                step.iter().map(|c| (c.base_logit, &c.features)),
            );
            let grad = proposal::gradient(
                &before.params,
                &ev,
                &cfg,
                step.iter().map(|c| &c.features),
                action,
                report.clipped_credit,
            );
            let (params, optimizer) =
                optimizer_step(&cfg.optimizer, &before.params, &before.optimizer, &grad);
            let expected = RetainedState { params, optimizer };
            match report.outcome {
                UpdateOutcome::Retained => {
                    retained += 1;
                    assert!(candidate.is_some_and(|c| same(&c, &expected)));
                    assert!(same(adapter.retained(), &expected));
                }
                UpdateOutcome::RolledBack(_) => {
                    rolled_back += 1;
                    assert!(candidate.is_some_and(|c| same(&c, &expected)));
                    assert!(same(adapter.retained(), &before));
                }
                UpdateOutcome::Skipped(_) => {
                    skipped += 1;
                    assert!(candidate.is_none());
                    assert!(same(adapter.retained(), &before));
                }
            }
        }
        assert!(
            retained > 0 && rolled_back > 0 && skipped > 0,
            "retained {retained}, rolled back {rolled_back}, skipped {skipped}"
        );
    }

    /// Zero parameters give `r = 0`, so the policy is the frozen one:
    /// base logits `(0, ln 3)` give `pi = (1/4, 3/4)` and drift 0.
    #[test]
    fn a_zero_reranker_scores_the_frozen_policy() {
        let step = [
            Candidate::movement(0.0, [1.0, -1.0], [0.0; 4]),
            Candidate::movement(3.0f32.ln(), [0.5, 2.0], [0.0; 4]),
        ];
        let p = Params::<2, 3>::zeros().policy::<4>(1.5, &step).unwrap();
        let probs: [f32; 2] = core::array::from_fn(|j| libm::expf(p.log_pit()[j]));
        assert!((probs[0] - 0.25).abs() < 1e-6 && (probs[1] - 0.75).abs() < 1e-6);
        assert_eq!(p.log_pit(), p.log_pi0());
        assert_eq!(p.drift(), 0.0);
        assert!(Params::<2, 3>::zeros().policy::<1>(1.5, &step).is_err());
    }

    /// `logit_gradient` against central differences of `sum_j dz_j zt_j`.
    #[test]
    fn logit_gradient_matches_finite_differences() {
        let mut rng = SplitMix64::new(5);
        let step: [Candidate<2>; 3] = core::array::from_fn(|_| {
            let f = [rng.next_symmetric_f32(1.0), rng.next_symmetric_f32(1.0)];
            Candidate::movement(rng.next_symmetric_f32(1.0), f, [0.0; 4])
        });
        let dz = [0.7f32, -1.3, 0.4];
        let params = Params::<2, 3>::initial(9);
        let alpha = 1.5;
        let objective = |p: &Params<2, 3>| -> f64 {
            let pol = p.policy::<4>(alpha, &step).unwrap();
            pol.logits()
                .iter()
                .zip(&dz)
                .map(|(&z, &d)| f64::from(z) * f64::from(d))
                .sum()
        };
        let grad = params
            .policy::<4>(alpha, &step)
            .unwrap()
            .logit_gradient(&params, &step, &dz);
        let analytic: [f32; 13] = {
            let mut out = [0.0; 13];
            for (o, g) in out.iter_mut().zip(grad.iter()) {
                *o = *g;
            }
            out
        };
        let h = 1e-2f32;
        let mut index = 0;
        for part in 0..4 {
            let len = params.parts()[part].len();
            for i in 0..len {
                let mut plus = params;
                plus.parts_mut()[part][i] += h;
                let mut minus = params;
                minus.parts_mut()[part][i] -= h;
                let fd = (objective(&plus) - objective(&minus)) / (2.0 * f64::from(h));
                let g = f64::from(analytic[index]);
                assert!(
                    (g - fd).abs() <= 2e-3 + 1e-2 * fd.abs(),
                    "{part}/{i}: {g} vs {fd}"
                );
                index += 1;
            }
        }
        assert_eq!(index, 2 * 3 + 3 + 3 + 1);
    }

    /// SGD by hand: `phi+ = phi - lr g`.
    #[test]
    fn one_sgd_step_by_hand() {
        let mut grad = Params::<2, 3>::zeros();
        for part in grad.parts_mut() {
            for x in part.iter_mut() {
                *x = 2.0;
            }
        }
        let state = RetainedState {
            params: Params::<2, 3>::zeros(),
            optimizer: crate::optim::OptimizerState::fresh(),
        };
        let next = state.step(&Optimizer::Sgd { lr: 0.25 }, &grad);
        assert!(next.params.iter().all(|&x| x == -0.5));
        assert_eq!(next.params.iter().count(), 2 * 3 + 3 + 3 + 1);
    }
}
