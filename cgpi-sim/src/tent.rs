//! A generic entropy-minimisation TTA baseline (Tent-style) on the same
//! residual reranker as CGPI: after every decision, one optimiser step on the
//! entropy of the adapted policy, always committed, no verification.
//!
//! Owns: its own reranker state. Must not touch: CGPI's adapter. It uses the
//! core's reranker, policy and optimiser, so the only difference from CGPI is
//! the learning signal and the absence of verification.

use cgpi_core::optim::optimizer_step;
use cgpi_core::policy::evaluate;
use cgpi_core::{Candidate, Config, OptimizerState, Params};

/// Tent on the reranker `r_phi` of `method.md` §1.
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

    /// The adapted probabilities for a step under the current parameters.
    pub fn probs(&self, candidates: &[Candidate<F>]) -> Vec<f32> {
        let ev = evaluate::<N, F, H>(
            &self.params,
            self.config.alpha,
            candidates.iter().map(|c| (c.base_logit, &c.features)),
        );
        ev.log_pit().iter().map(|&l| libm::expf(l)).collect()
    }

    /// One step on the entropy `H(pit) = -sum_j p_j log p_j` of this state:
    /// `dH/dzt_j = -p_j (log p_j + H)`, then through `alpha tanh(r)` and the MLP.
    pub fn adapt(&mut self, candidates: &[Candidate<F>]) {
        let alpha = self.config.alpha;
        let ev = evaluate::<N, F, H>(
            &self.params,
            alpha,
            candidates.iter().map(|c| (c.base_logit, &c.features)),
        );
        let entropy: f32 = ev.log_pit().iter().map(|&l| -libm::expf(l) * l).sum();
        let mut grad = Params::<F, H>::zeros();
        for (j, c) in candidates.iter().enumerate().take(ev.n) {
            let lp = ev.log_pit[j];
            let p = libm::expf(lp);
            let dz = -p * (lp + entropy);
            let t = ev.tanh_r[j];
            let dr = dz * alpha * (1.0 - t * t);
            self.params
                .accumulate_gradient(&c.features, &ev.forward[j], dr, &mut grad);
        }
        grad.add_scaled(2.0 * self.config.lambda_reg, &self.params);
        let (p, o) = optimizer_step(&self.config.optimizer, &self.params, &self.optimizer, &grad);
        if p.is_finite() && o.is_finite() {
            self.params = p;
            self.optimizer = o;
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
