//! The simulated frozen backbone and perception side.
//!
//! Owns: how a navigation state becomes CGPI's inputs: the candidates' base
//! logits, reranker features and pre-action evidence, and the grounded
//! evidence after a move. Must not touch: the adapter; it only produces what
//! a real perception computer would send.
//!
//! # Premises (written down before any CGPI result was looked at)
//!
//! * **True local consequence.** Moving `u -> v` has normalised progress
//!   `q = (d(u, goal) - d(v, goal)) / |uv|` in `[-1, 1]` (geodesic `d`). STOP
//!   at `u` is right when `d(u, goal) < 3 m`.
//! * **Backbone.** A competent policy scores a move by a noisy estimate of
//!   `q`: `z0 = 3 q_hat + shift * w . a(v) + noise`. `a(v)` is the
//!   appearance of the target viewpoint (two features, per node, drawn
//!   per world, unrelated to progress). In *seen* worlds `shift = 0`. In
//!   *unseen* worlds `shift > 0`: a systematic, feature-correlated
//!   preference for some appearances. STOP is scored by a noisy estimate of
//!   completion plus a stop bias, 0 when seen; in an unseen world it is
//!   drawn from `±stop_bias`, so the backbone stops early or late.
//! * **Evidence.** The four views (Goal, Progress, Grounding, Risk) are
//!   noisy estimates of the true consequence, each with its own gain, bias
//!   and noise. The pre-action hypothesis has `hypothesis_noise`. The grounded
//!   evidence after the move is measured from the next observation, with
//!   the smaller `grounded_noise`. Risk is high for revisits. STOP carries
//!   completion evidence.
//! * **Reranker features.** `f = (a(v)_0, a(v)_1, q_hat, revisit, 4 distractors)`.
//!   They carry the appearance that causes the shift, the backbone's own
//!   progress estimate, a revisit flag, and pure noise.
//! * **Normalisation.** `mu, sigma` are measured on seen worlds only
//!   (`run::seen_statistics`).
//!
//! The parameters are not tuned to make CGPI win; `cgpi eval` and the sweep
//! report where it does not.

use cgpi_core::{Candidate, Evidence, K};
use serde::Serialize;

use crate::world::NavGraph;

/// Reranker feature width used by the simulator (the firmware profile's `F`).
pub const F: usize = cgpi_core::profile::firmware::F;
/// Candidate capacity (the firmware profile's `N`): moves beyond `N - 1` are dropped, farthest first.
pub const N: usize = cgpi_core::profile::firmware::N;
/// The R2R success radius.
pub const SUCCESS_RADIUS: f32 = 3.0;

/// The core's integer PRNG (SplitMix64) with a Box–Muller normal;
/// identical on every platform.
#[derive(Clone, Debug)]
pub struct SimRng(cgpi_core::rng::SplitMix64);

impl SimRng {
    pub fn new(seed: u64) -> Self {
        SimRng(cgpi_core::rng::SplitMix64::new(
            seed ^ 0x5DEE_CE66_D1CE_4E5B,
        ))
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0.next_u64()
    }
    pub fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / 16_777_216.0
    }
    pub fn normal(&mut self) -> f32 {
        let u1 = self.unit().max(1e-7);
        let u2 = self.unit();
        libm::sqrtf(-2.0 * libm::logf(u1)) * libm::cosf(2.0 * core::f32::consts::PI * u2)
    }
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n.max(1) as u64) as usize
    }
}

/// The knobs of the simulated backbone and perception.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct PerceptionParams {
    /// Weight of the appearance preference in unseen worlds.
    pub shift: f32,
    /// Magnitude of the unseen worlds' STOP bias (drawn as `±stop_bias`).
    pub stop_bias: f32,
    /// Noise of the backbone's own progress estimate.
    pub backbone_noise: f32,
    /// Noise of the pre-action hypothesis.
    pub hypothesis_noise: f32,
    /// Noise of the grounded evidence.
    pub grounded_noise: f32,
}

impl Default for PerceptionParams {
    fn default() -> Self {
        PerceptionParams {
            shift: 2.0,
            stop_bias: 2.0,
            backbone_noise: 0.3,
            hypothesis_noise: 0.8,
            grounded_noise: 0.3,
        }
    }
}

/// Per view: gain on the true consequence, bias (Goal, Progress, Grounding, Risk).
const VIEW_GAIN: [f32; K] = [0.8, 1.0, 0.6, 0.5];
const VIEW_BIAS: [f32; K] = [0.2, 0.0, -0.1, 0.3];
/// Relative noise of each view.
const VIEW_NOISE: [f32; K] = [1.0, 0.8, 1.2, 1.0];

/// A world as the backbone sees it: the graph plus per-node appearance and
/// the world's shift (seen or unseen).
#[derive(Clone, Debug)]
pub struct SimWorld {
    pub graph: NavGraph,
    /// Two appearance features per node.
    pub appearance: Vec<[f32; 2]>,
    /// Direction in appearance space the unseen backbone prefers.
    pub preference: [f32; 2],
    /// 0 in seen worlds, `params.shift` in unseen ones.
    pub shift: f32,
    /// The world's STOP bias.
    pub stop_bias: f32,
    pub seen: bool,
}

impl SimWorld {
    /// Decorates `graph` with appearance drawn from `seed`.
    pub fn new(graph: NavGraph, seed: u64, seen: bool, params: &PerceptionParams) -> Self {
        let mut rng = SimRng::new(seed);
        let appearance = (0..graph.len())
            .map(|_| [rng.normal(), rng.normal()])
            .collect();
        let angle = 2.0 * core::f32::consts::PI * rng.unit();
        let sign = if rng.below(2) == 0 { 1.0 } else { -1.0 };
        SimWorld {
            graph,
            appearance,
            preference: [libm::cosf(angle), libm::sinf(angle)],
            shift: if seen { 0.0 } else { params.shift },
            stop_bias: if seen { 0.0 } else { sign * params.stop_bias },
            seen,
        }
    }
}

/// What is hidden behind each candidate (the oracle side).
#[derive(Clone, Debug)]
pub struct StepTruth {
    /// Target node of each move; `None` for STOP.
    pub targets: Vec<Option<usize>>,
    /// Normalised progress of each move (0 for STOP).
    pub progress: Vec<f32>,
}

fn view_noise(rng: &mut SimRng, sigma: f32) -> Evidence {
    let mut e = [0.0; K];
    for (x, s) in e.iter_mut().zip(VIEW_NOISE) {
        *x = sigma * s * rng.normal();
    }
    e
}

/// The evidence views of a move with true progress `q` (and a revisit flag).
fn move_evidence(q: f32, revisit: bool, noise: Evidence) -> Evidence {
    let mut e = [0.0; K];
    for k in 0..K {
        let signal = if k == 3 {
            // Risk: revisits are risky, progress is safe.
            -q + if revisit { 1.0 } else { 0.0 }
        } else {
            q
        };
        e[k] = VIEW_GAIN[k] * signal + VIEW_BIAS[k] + noise[k];
    }
    e
}

/// Completion in `[-1, 1]`: 1 at the goal, -1 beyond twice the success radius.
fn completion(d: f32) -> f32 {
    (1.0 - d / SUCCESS_RADIUS).clamp(-1.0, 1.0)
}

/// Builds the step at node `u` (goal `goal`, `visited` so far): candidates
/// for the neighbours (the nearest `N - 1` when more) and STOP last.
pub fn make_step(
    world: &SimWorld,
    u: usize,
    goal: usize,
    visited: &[usize],
    params: &PerceptionParams,
    rng: &mut SimRng,
) -> (Vec<Candidate<F>>, StepTruth) {
    let g = &world.graph;
    let mut nbrs: Vec<usize> = g.neighbors[u].clone();
    nbrs.sort_by(|&a, &b| {
        g.edge_length(u, a)
            .total_cmp(&g.edge_length(u, b))
            .then(a.cmp(&b))
    });
    nbrs.truncate(N - 1);
    let du = g.geodesic(u, goal);
    let mut cands = Vec::with_capacity(nbrs.len() + 1);
    let mut truth = StepTruth {
        targets: Vec::new(),
        progress: Vec::new(),
    };
    for &v in &nbrs {
        let len = g.edge_length(u, v).max(1e-3);
        let q = ((du - g.geodesic(v, goal)) / len).clamp(-1.0, 1.0);
        let q_hat = q + params.backbone_noise * rng.normal();
        let a = world.appearance[v];
        let revisit = visited.contains(&v);
        let z0 = 3.0 * q_hat
            + world.shift * (world.preference[0] * a[0] + world.preference[1] * a[1])
            + 0.2 * rng.normal();
        let mut f = [0.0f32; F];
        f[0] = a[0];
        f[1] = a[1];
        f[2] = q_hat;
        f[3] = if revisit { 1.0 } else { 0.0 };
        for x in f.iter_mut().skip(4) {
            *x = rng.normal();
        }
        let h = move_evidence(q, revisit, view_noise(rng, params.hypothesis_noise));
        cands.push(Candidate::movement(z0, f, h));
        truth.targets.push(Some(v));
        truth.progress.push(q);
    }
    let c = completion(du);
    let c_hat = c + params.backbone_noise * rng.normal();
    let z_stop = 3.0 * c_hat - 1.0 + world.stop_bias + 0.2 * rng.normal();
    let mut f = [0.0f32; F];
    let a = world.appearance[u];
    f[0] = a[0];
    f[1] = a[1];
    f[2] = c_hat;
    for x in f.iter_mut().skip(4) {
        *x = rng.normal();
    }
    let mut ce = view_noise(rng, params.hypothesis_noise);
    for (k, x) in ce.iter_mut().enumerate() {
        *x += VIEW_GAIN[k] * c + VIEW_BIAS[k];
    }
    cands.push(Candidate::stop(z_stop, f, ce));
    truth.targets.push(None);
    truth.progress.push(0.0);
    (cands, truth)
}

/// The grounded evidence after moving with true progress `q`.
pub fn grounded(q: f32, revisit: bool, params: &PerceptionParams, rng: &mut SimRng) -> Evidence {
    move_evidence(q, revisit, view_noise(rng, params.grounded_noise))
}
