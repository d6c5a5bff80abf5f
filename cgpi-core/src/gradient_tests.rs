//! The analytic proposal gradient (`docs/METHOD.md` §3) against central finite
//! differences of an f64 loss written here from the spec, and the optimiser
//! steps against their formulas.
//!
//! Tolerance: the core's gradient is f32 from a few hundred operations, so
//! its relative error is ~1e-5; central differences in f64 with h = 1e-6 have
//! truncation error ~h^2 and rounding ~1e-10. We accept
//! `|g - fd| <= 2e-4 + 1e-3 |fd|`.
//!
//! Unit tests of the crate, because `proposal`, `policy` and `optim` are
//! private.

extern crate std;
use std::vec;
use std::vec::Vec;

use crate::optim::optimizer_step;
use crate::policy::evaluate;
use crate::rng::SplitMix64;
use crate::{proposal, Candidate, CandidateKind, Config, Optimizer, OptimizerState, Params};

/// Test inputs from the core's own integer PRNG.
struct Rng(SplitMix64);

impl Rng {
    fn new(seed: u64) -> Self {
        Rng(SplitMix64::new(seed))
    }
    /// Uniform in [lo, hi).
    fn uniform(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.0.next_unit_f32()
    }
    fn below(&mut self, n: usize) -> usize {
        (self.0.next_u64() % n as u64) as usize
    }
}

/// A random valid step of 1..=N candidates, one STOP with probability `p_stop`.
fn random_step(rng: &mut Rng, p_stop: f32) -> Vec<Candidate<F>> {
    let n = 1 + rng.below(N);
    let stop_at = (rng.uniform(0.0, 1.0) < p_stop).then(|| rng.below(n));
    (0..n)
        .map(|j| {
            let z0 = rng.uniform(-3.0, 3.0);
            let f: [f32; F] = core::array::from_fn(|_| rng.uniform(-2.0, 2.0));
            let h: [f32; 4] = core::array::from_fn(|_| rng.uniform(-1.5, 1.5));
            if Some(j) == stop_at {
                Candidate::stop(z0, f, h)
            } else {
                Candidate::movement(z0, f, h)
            }
        })
        .collect()
}

const N: usize = 5;
const F: usize = 3;
const H: usize = 4;

/// `L(phi)` of paper Eq. 6 in f64, with `theta` in `Params::parts` order
/// (W1 column-major, b1, w2, b2).
fn loss_f64(theta: &[f64], cfg: &Config, step: &[Candidate<F>], action: usize, ahat: f64) -> f64 {
    let w1 = |i: usize, j: usize| theta[j * H + i];
    let b1 = |i: usize| theta[H * F + i];
    let w2 = |i: usize| theta[H * F + H + i];
    let b2 = theta[H * F + 2 * H];
    let alpha = cfg.alpha as f64;
    let mut z0 = Vec::new();
    let mut zt = Vec::new();
    for c in step {
        let mut r = b2;
        for i in 0..H {
            let mut u = b1(i);
            for j in 0..F {
                u += w1(i, j) * c.features[j] as f64;
            }
            r += w2(i) * u.tanh();
        }
        z0.push(c.base_logit as f64);
        zt.push(c.base_logit as f64 + alpha * r.tanh());
    }
    let lsm = |z: &[f64]| {
        let m = z.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let s: f64 = z.iter().map(|x| (x - m).exp()).sum();
        z.iter().map(|x| x - m - s.ln()).collect::<Vec<_>>()
    };
    let lp0 = lsm(&z0);
    let lpt = lsm(&zt);
    let d: f64 = lpt.iter().zip(&lp0).map(|(t, o)| t.exp() * (t - o)).sum();
    let norm2: f64 = theta.iter().map(|x| x * x).sum();
    -ahat * lpt[action] + cfg.lambda_kl as f64 * d + cfg.lambda_reg as f64 * norm2
}

fn random_params(rng: &mut Rng, scale: f32) -> Params<F, H> {
    let mut p = Params::<F, H>::zeros();
    for part in p.parts_mut() {
        for x in part.iter_mut() {
            *x = rng.uniform(-scale, scale);
        }
    }
    p
}

#[test]
fn analytic_gradient_matches_finite_differences() {
    let mut rng = Rng::new(2026);
    let mut stop_cases = 0;
    for case in 0..60 {
        let cfg = Config {
            alpha: rng.uniform(0.5, 3.0),
            lambda_kl: rng.uniform(0.0, 1.0),
            lambda_reg: rng.uniform(0.0, 0.1),
            ..Config::default()
        };
        let step = random_step(&mut rng, 0.7);
        let action = rng.below(step.len());
        if step[action].kind == CandidateKind::Stop {
            stop_cases += 1;
        }
        let ahat = rng.uniform(-cfg.a_max, cfg.a_max);
        let params = random_params(&mut rng, 1.0);
        let pairs = step.iter().map(|c| (c.base_logit, &c.features));
        let ev = evaluate::<N, F, H>(&params, cfg.alpha, pairs);
        let g = proposal::gradient(
            &params,
            &ev,
            &cfg,
            step.iter().map(|c| &c.features),
            action,
            ahat,
        );

        let theta: Vec<f64> = params.iter().map(|&x| x as f64).collect();

        let h = 1e-6;
        for (k, &gk) in g.iter().enumerate() {
            let mut plus = theta.clone();
            let mut minus = theta.clone();
            plus[k] += h;
            minus[k] -= h;
            let fd = (loss_f64(&plus, &cfg, &step, action, ahat as f64)
                - loss_f64(&minus, &cfg, &step, action, ahat as f64))
                / (2.0 * h);
            let err = (gk as f64 - fd).abs();
            assert!(
                err <= 2e-4 + 1e-3 * fd.abs(),
                "case {case}, parameter {k}: analytic {gk} vs finite difference {fd}"
            );
        }
    }
    assert!(stop_cases >= 5, "STOP executed in only {stop_cases} cases");
}

#[test]
fn gradient_at_phi0_only_reaches_the_output_layer() {
    // w2 = 0 at phi0, so dr/dW1 = dr/db1 = 0 (docs/METHOD.md §1): only w2 and b2 move first.
    let mut rng = Rng::new(3);
    let cfg = Config::default();
    let step = random_step(&mut rng, 0.0);
    let params = Params::<F, H>::initial(cfg.seed);
    let ev = evaluate::<N, F, H>(
        &params,
        cfg.alpha,
        step.iter().map(|c| (c.base_logit, &c.features)),
    );
    let cfg0 = Config {
        lambda_reg: 0.0,
        ..cfg
    };
    let g = proposal::gradient(
        &params,
        &ev,
        &cfg0,
        step.iter().map(|c| &c.features),
        0,
        1.0,
    );
    assert!(g.w1.iter().all(|&x| x == 0.0) && g.b1.iter().all(|&x| x == 0.0));
    if step.len() > 1 {
        assert!(g.w2.iter().any(|&x| x != 0.0));
    }
}

/// Adam by the formula of docs/METHOD.md §3, in f64, for one scalar.
#[allow(clippy::too_many_arguments)]
fn adam64(
    phi: f64,
    m: f64,
    v: f64,
    t: u32,
    g: f64,
    lr: f64,
    b1: f64,
    b2: f64,
    eps: f64,
) -> (f64, f64, f64) {
    let t1 = (t + 1) as f64;
    let m1 = b1 * m + (1.0 - b1) * g;
    let v1 = b2 * v + (1.0 - b2) * g * g;
    let phi1 = phi - lr * (m1 / (1.0 - b1.powf(t1))) / ((v1 / (1.0 - b2.powf(t1))).sqrt() + eps);
    (phi1, m1, v1)
}

#[test]
fn adam_steps_follow_the_formula() {
    let mut rng = Rng::new(9);
    let (lr, b1, b2, eps) = (0.05f32, 0.8f32, 0.95f32, 1e-8f32);
    let opt = Optimizer::Adam {
        lr,
        beta1: b1,
        beta2: b2,
        eps,
    };
    let mut phi = random_params(&mut rng, 1.0);
    let mut omega = OptimizerState::<F, H>::fresh();
    let mut phi64: Vec<f64> = phi.iter().map(|&x| x as f64).collect();
    let mut m64 = vec![0.0f64; phi64.len()];
    let mut v64 = vec![0.0f64; phi64.len()];
    for t in 0..5u32 {
        let g = random_params(&mut rng, 2.0);
        let (p1, o1) = optimizer_step(&opt, &phi, &omega, &g);
        assert_eq!(o1.step, t + 1);
        for (k, &gk) in g.iter().enumerate() {
            let (p, m, v) = adam64(
                phi64[k], m64[k], v64[k], t, gk as f64, lr as f64, b1 as f64, b2 as f64, eps as f64,
            );
            phi64[k] = p;
            m64[k] = m;
            v64[k] = v;
        }
        for (k, ((&p, &m), &v)) in p1.iter().zip(o1.m.iter()).zip(o1.v.iter()).enumerate() {
            assert!(
                (p as f64 - phi64[k]).abs() <= 1e-5,
                "t={t} k={k}: {p} vs {}",
                phi64[k]
            );
            assert!((m as f64 - m64[k]).abs() <= 1e-5);
            assert!((v as f64 - v64[k]).abs() <= 1e-5);
        }
        // The input state is not modified: the step returns a new value.
        assert_eq!(omega.step, t);
        phi = p1;
        omega = o1;
        // Keep the references in lock-step with the f32 values.
        phi64 = phi.iter().map(|&x| x as f64).collect();
    }
    // First Adam step moves every coordinate by about lr (|m_hat / sqrt(v_hat)| = 1).
    let g = random_params(&mut rng, 2.0);
    let p0 = random_params(&mut rng, 1.0);
    let (p1, _) = optimizer_step(&opt, &p0, &OptimizerState::fresh(), &g);
    for ((a, b), gk) in p1.iter().zip(p0.iter()).zip(g.iter()) {
        assert!(((b - a) - lr * gk.signum()).abs() < 1e-4);
    }
}

#[test]
fn sgd_step_follows_the_formula_and_leaves_omega() {
    let mut rng = Rng::new(10);
    let opt = Optimizer::Sgd { lr: 0.3 };
    let phi = random_params(&mut rng, 1.0);
    let g = random_params(&mut rng, 1.0);
    let omega = OptimizerState::<F, H>::fresh();
    let (p1, o1) = optimizer_step(&opt, &phi, &omega, &g);
    for ((&a, &b), &gk) in p1.iter().zip(phi.iter()).zip(g.iter()) {
        assert_eq!(a, b - 0.3 * gk);
    }
    assert_eq!(o1, omega);
}
