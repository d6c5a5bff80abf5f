//! The optimiser step that turns a proposal gradient into a candidate
//! (`docs/METHOD.md` §3): SGD and Adam, written out by hand.
//!
//! Owns: [`OptimizerState`] (`omega`) and [`optimizer_step`].
//! Must not touch: the retained state. A step reads `(phi_t, omega_t)` and
//! returns `(phi+, omega+)` by value; whether it persists is decided by
//! retention (§4), so rollback is simply not assigning the candidate.

use postcard::experimental::max_size::MaxSize;
use serde::{Deserialize, Serialize};

use crate::config::Optimizer;
use crate::reranker::Params;

/// `omega`: Adam's step count and moments. SGD leaves it untouched.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, MaxSize)]
pub struct OptimizerState<const F: usize, const H: usize> {
    /// Adam's step count `t`.
    pub step: u32,
    /// First moment `m`.
    pub m: Params<F, H>,
    /// Second moment `v`.
    pub v: Params<F, H>,
}

impl<const F: usize, const H: usize> OptimizerState<F, H> {
    /// A fresh `omega`: `t = 0`, zero moments.
    pub fn fresh() -> Self {
        OptimizerState {
            step: 0,
            m: Params::zeros(),
            v: Params::zeros(),
        }
    }

    /// True when no moment is NaN or infinite.
    pub fn is_finite(&self) -> bool {
        self.m.is_finite() && self.v.is_finite()
    }
}

/// One optimiser step (`docs/METHOD.md` §3):
///
/// ```text
/// SGD:  phi+ = phi - lr g
/// Adam: t+ = t + 1; m+ = b1 m + (1-b1) g; v+ = b2 v + (1-b2) g^2;
///       phi+ = phi - lr (m+ / (1 - b1^t+)) / (sqrt(v+ / (1 - b2^t+)) + eps)
/// ```
pub fn optimizer_step<const F: usize, const H: usize>(
    optimizer: &Optimizer,
    params: &Params<F, H>,
    state: &OptimizerState<F, H>,
    grad: &Params<F, H>,
) -> (Params<F, H>, OptimizerState<F, H>) {
    let mut next = *params;
    let mut omega = *state;
    optimizer_step_in_place(optimizer, &mut next, &mut omega, grad);
    (next, omega)
}

/// [`optimizer_step`] on `(phi, omega)` in place (the same operations in the
/// same order, so the same bits), without a second copy on the stack.
pub fn optimizer_step_in_place<const F: usize, const H: usize>(
    optimizer: &Optimizer,
    next: &mut Params<F, H>,
    omega: &mut OptimizerState<F, H>,
    grad: &Params<F, H>,
) {
    match *optimizer {
        Optimizer::Sgd { lr } => {
            next.add_scaled(-lr, grad);
        }
        Optimizer::Adam {
            lr,
            beta1,
            beta2,
            eps,
        } => {
            omega.step = omega.step.saturating_add(1);
            let t = omega.step as f32;
            let c1 = 1.0 - libm::powf(beta1, t);
            let c2 = 1.0 - libm::powf(beta2, t);
            let parts = next
                .parts_mut()
                .into_iter()
                .zip(omega.m.parts_mut())
                .zip(omega.v.parts_mut().into_iter().zip(grad.parts()));
            // On the processor's best code path (`isa`, same bits on each).
            crate::isa::dispatch(
                #[inline(always)]
                || {
                    for ((phi, m), (v, g)) in parts {
                        let scalars = phi.iter_mut().zip(m.iter_mut()).zip(v.iter_mut().zip(g));
                        for ((phi, m), (v, &g)) in scalars {
                            *m = beta1 * *m + (1.0 - beta1) * g;
                            *v = beta2 * *v + (1.0 - beta2) * g * g;
                            let m_hat = *m / c1;
                            let v_hat = *v / c2;
                            *phi -= lr * m_hat / (sqrt(v_hat) + eps);
                        }
                    }
                },
            );
        }
    }
}

/// IEEE `sqrt` (correctly rounded, so the same bits either way): the
/// FPU's instruction with the `core-float-math` feature (the firmware;
/// libm's `sqrtf` is software on the Cortex-M, 64 estimated M4 cycles a
/// call against 14, `docs/CYCLES.md`), else libm's `sqrtf` (an instruction
/// on x86-64 and AArch64 already).
#[inline(always)]
fn sqrt(x: f32) -> f32 {
    #[cfg(feature = "core-float-math")]
    {
        core::f32::math::sqrt(x)
    }
    #[cfg(not(feature = "core-float-math"))]
    {
        libm::sqrtf(x)
    }
}
