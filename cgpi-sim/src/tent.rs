//! A generic entropy-minimisation TTA baseline (Tent-style) on the same
//! residual reranker as CGPI: after every decision, one optimiser step on the
//! entropy of the adapted policy, always committed, no verification.
//!
//! Owns: its own reranker state. Must not touch: CGPI's adapter. It uses the
//! core's reranker, policy and optimiser, so the only difference from CGPI is
//! the learning signal and the absence of verification.

use cgpi_core::{Candidate, Config, OptimizerState, Params, RetainedState, StepPolicy};

/// Tent on the reranker `r_phi` of `docs/METHOD.md` §1.
#[derive(Clone, Debug)]
pub struct Tent<const N: usize, const F: usize, const H: usize> {
    pub params: Params<F, H>,
    pub optimizer: OptimizerState<F, H>,
    config: Config,
}

impl<const N: usize, const F: usize, const H: usize> Tent<N, F, H> {
    /// Starts at the same `phi0` as CGPI under `config` (its alpha, optimiser, seed and L2 weight).
    pub fn new(config: Config) -> Self {
        Tent {
            params: Params::initial(config.seed),
            optimizer: OptimizerState::fresh(),
            config,
        }
    }

    /// Back to `phi0` (for episode-reset runs).
    pub fn reset(&mut self) {
        *self = Self::new(self.config);
    }

    fn policy(&self, candidates: &[Candidate<F>]) -> StepPolicy<N, H> {
        self.params
            .policy::<N>(self.config.alpha, candidates)
            .unwrap_or_else(|e| panic!("simulator produced an invalid step: {e}"))
    }

    /// The adapted probabilities for a step under the current parameters.
    pub fn probs(&self, candidates: &[Candidate<F>]) -> Vec<f32> {
        let policy = self.policy(candidates);
        policy.log_pit().iter().map(|&l| libm::expf(l)).collect()
    }

    /// One step on the entropy `H(pit) = -sum_j p_j log p_j` of this state:
    /// `dH/dzt_j = -p_j (log p_j + H)`, then through `alpha tanh(r)` and the MLP.
    pub fn adapt(&mut self, candidates: &[Candidate<F>]) {
        let policy = self.policy(candidates);
        let log_pit = policy.log_pit();
        let entropy: f32 = log_pit.iter().map(|&l| -libm::expf(l) * l).sum();
        let dz: Vec<f32> = log_pit
            .iter()
            .map(|&lp| -libm::expf(lp) * (lp + entropy))
            .collect();
        let mut grad = policy.logit_gradient(&self.params, candidates, &dz);
        grad.add_scaled(2.0 * self.config.lambda_reg, &self.params);
        let state = RetainedState {
            params: self.params,
            optimizer: self.optimizer,
        };
        let next = state.step(&self.config.optimizer, &grad);
        if next.params.is_finite() && next.optimizer.is_finite() {
            self.params = next.params;
            self.optimizer = next.optimizer;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn entropy_goes_down_on_a_repeated_state() {
        let cfg = Config {
            optimizer: cgpi_core::Optimizer::Sgd { lr: 0.5 },
            lambda_reg: 0.0,
            ..Config::default()
        };
        let mut t = Tent::<4, 2, 3>::new(cfg);
        let step = [
            Candidate::movement(0.1, [1.0, 0.0], [0.0; 4]),
            Candidate::movement(0.0, [0.0, 1.0], [0.0; 4]),
            Candidate::movement(-0.1, [-1.0, 0.5], [0.0; 4]),
        ];
        let h = |p: &[f32]| -p.iter().map(|x| x * x.ln()).sum::<f32>();
        let h0 = h(&t.probs(&step));
        for _ in 0..30 {
            t.adapt(&step);
        }
        let h1 = h(&t.probs(&step));
        assert!(h1 < h0 - 0.05, "entropy {h0} -> {h1}");
    }
}
