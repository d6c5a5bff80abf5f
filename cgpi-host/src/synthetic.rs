//! A synthetic episode stream for the `cgpi demo` main job.
//!
//! Owns: a seeded toy task with the structure CGPI is built for, stated here
//! before any result was looked at. An agent is `d` steps from its goal.
//! Each step offers 3–6 moves and STOP. Move `j` has a true progress
//! `p_j in [-1, 1]` (positive brings the goal a step closer when
//! `p_j > 0.3`, negative takes it a step away when `p_j < -0.3`).
//! The frozen backbone scores `z0_j = 2 p_j + shift * a_j + noise`, where
//! `a_j` is an appearance feature unrelated to progress: the shift makes it
//! prefer the wrong moves. The reranker sees `f = (a_j, cue_j, 6 distractors)`
//! with `cue_j` a noisy progress cue. Each evidence view is `p_j` plus its own
//! noise and bias; the pre-action hypothesis is noisier than the grounded
//! evidence after the move. STOP carries completion evidence `1 - d/2` plus
//! noise, and its logit makes the backbone stop a little early.
//!
//! Must not touch: the adapter's internals. This is a placeholder for the
//! navigation-graph simulator, not an evaluation of the paper's claims.

use cgpi_core::{Candidate, CandidateKind, Evidence, Outcome};

/// Reranker feature width of the demo (the firmware profile's `F`).
pub const F: usize = 8;

/// xorshift64* with a Box–Muller normal.
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0xD1B5_4A32_D192_ED03 | 1)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / 16_777_216.0
    }
    pub fn uniform(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.unit()
    }
    pub fn normal(&mut self) -> f32 {
        let u1 = self.unit().max(1e-7);
        let u2 = self.unit();
        libm::sqrtf(-2.0 * libm::logf(u1)) * libm::cosf(2.0 * core::f32::consts::PI * u2)
    }
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
}

/// Strength of the backbone's shift and the evidence noise.
#[derive(Clone, Copy, Debug)]
pub struct Difficulty {
    /// Weight of the appearance feature in the backbone logits.
    pub shift: f32,
    /// Standard deviation of the grounded evidence noise (the hypothesis has twice that).
    pub evidence_noise: f32,
}

impl Default for Difficulty {
    fn default() -> Self {
        Difficulty {
            shift: 2.5,
            evidence_noise: 0.4,
        }
    }
}

/// Per-view evidence bias: each view is a differently biased estimate.
const VIEW_BIAS: Evidence = [0.1, -0.1, 0.05, 0.0];

/// One step of the task: the candidates and their hidden true progress.
#[derive(Clone, Debug)]
pub struct ToyStep {
    pub candidates: Vec<Candidate<F>>,
    /// True progress of each candidate (0 for STOP); never shown to the adapter.
    pub progress: Vec<f32>,
}

/// Generates the step seen at distance `d` from the goal.
pub fn make_step(rng: &mut Rng, d: u32, diff: Difficulty) -> ToyStep {
    let moves = 3 + rng.below(4);
    let mut candidates = Vec::with_capacity(moves + 1);
    let mut progress = Vec::with_capacity(moves + 1);
    for _ in 0..moves {
        let p = rng.uniform(-1.0, 1.0);
        let a = rng.normal();
        let cue = p + 0.3 * rng.normal();
        let mut f = [0.0f32; F];
        f[0] = a;
        f[1] = cue;
        for x in f.iter_mut().skip(2) {
            *x = rng.normal();
        }
        let z0 = 2.0 * p + diff.shift * a + 0.3 * rng.normal();
        let mut h = [0.0f32; 4];
        for (k, hk) in h.iter_mut().enumerate() {
            *hk = p + VIEW_BIAS[k] + 2.0 * diff.evidence_noise * rng.normal();
        }
        candidates.push(Candidate::movement(z0, f, h));
        progress.push(p);
    }
    let completion = 1.0 - 0.5 * d as f32;
    let mut c = [0.0f32; 4];
    for ck in c.iter_mut() {
        *ck = completion + diff.evidence_noise * rng.normal();
    }
    let mut f = [0.0f32; F];
    f[1] = completion + 0.3 * rng.normal();
    // The backbone stops early: STOP looks attractive one step before the goal.
    let z_stop = 2.0 - 1.5 * d.saturating_sub(1) as f32 + 0.3 * rng.normal();
    candidates.push(Candidate::stop(z_stop, f, c));
    progress.push(0.0);
    ToyStep {
        candidates,
        progress,
    }
}

/// The grounded evidence after executing move `j` (noisy, less than the hypothesis).
pub fn grounded(rng: &mut Rng, progress: f32, diff: Difficulty) -> Evidence {
    let mut e = [0.0f32; 4];
    for (k, ek) in e.iter_mut().enumerate() {
        *ek = progress + VIEW_BIAS[k] + diff.evidence_noise * rng.normal();
    }
    e
}

/// Index of the largest probability (first on ties).
pub fn argmax(probs: &[f32]) -> usize {
    probs
        .iter()
        .enumerate()
        .fold((0, f32::NEG_INFINITY), |best, (i, &p)| {
            if p > best.1 {
                (i, p)
            } else {
                best
            }
        })
        .0
}

/// How an episode ended.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct EpisodeResult {
    pub success: bool,
    pub steps: u32,
}

/// The task state of one episode.
#[derive(Clone, Debug)]
pub struct Episode {
    pub distance: u32,
    pub steps: u32,
    pub done: bool,
    pub success: bool,
}

/// The step cap of an episode (as in R2R agents).
pub const STEP_CAP: u32 = 15;

impl Episode {
    pub fn new(rng: &mut Rng) -> Self {
        Episode {
            distance: 4 + rng.below(4) as u32,
            steps: 0,
            done: false,
            success: false,
        }
    }

    /// Executes candidate `j` of `step`; returns the outcome the adapter sees.
    pub fn execute(
        &mut self,
        rng: &mut Rng,
        step: &ToyStep,
        j: usize,
        diff: Difficulty,
    ) -> Outcome {
        self.steps += 1;
        let outcome = match step.candidates[j].kind {
            CandidateKind::Stop => {
                self.done = true;
                self.success = self.distance == 0;
                Outcome::stopped(j as u8)
            }
            CandidateKind::Move => {
                let p = step.progress[j];
                if p > 0.3 {
                    self.distance = self.distance.saturating_sub(1);
                } else if p < -0.3 {
                    self.distance += 1;
                }
                Outcome::moved(j as u8, grounded(rng, p, diff))
            }
        };
        if self.steps >= STEP_CAP && !self.done {
            self.done = true;
            self.success = self.distance == 0;
        }
        outcome
    }
}
