//! Property tests of the adapter's contracts (`docs/METHOD.md` §1–§5) on seeded
//! random streams: frozen-policy reproduction, state invariance under bad
//! input and rollback, the memory's ring discipline and the no-self-
//! verification rule, and the two protocols.

mod common;

use cgpi_core::{
    Ablation, Adapter, Candidate, CandidateKind, Config, DecideError, ObserveError, Optimizer,
    Outcome, Params, Protocol, SignalVariant, UpdateOutcome,
};
use common::{random_outcome, random_step, retained_bits, Rng};
use proptest::prelude::*;
use proptest::test_runner::RngSeed;

const N: usize = 6;
const F: usize = 4;
const H: usize = 5;
const M: usize = 8;
type A = Adapter<N, F, H, M>;

/// A configuration that proposes and retains often on random streams.
fn lively(seed: u64, variant: u8, protocol: Protocol) -> Config {
    Config {
        seed,
        delta_a: 0.05,
        delta_kl: 0.5,
        warmup: 2,
        signal: match variant % 4 {
            0 => SignalVariant::Cgpi,
            1 => SignalVariant::GroundedEvidence,
            2 => SignalVariant::RelativeHypothesis,
            _ => SignalVariant::AbsoluteHypothesis,
        },
        optimizer: if variant.is_multiple_of(2) {
            Optimizer::Adam {
                lr: 0.05,
                beta1: 0.9,
                beta2: 0.999,
                eps: 1e-8,
            }
        } else {
            Optimizer::Sgd { lr: 0.5 }
        },
        protocol,
        ..Config::default()
    }
}

/// `pi0` of a step, through the public scoring view with a zero reranker.
fn softmax_bits(step: &[Candidate<F>]) -> Vec<u32> {
    let policy = Params::<F, H>::zeros().policy::<N>(1.0, step).unwrap();
    policy
        .log_pi0()
        .iter()
        .map(|&l| libm::expf(l).to_bits())
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, rng_seed: RngSeed::Fixed(0xC6B1), failure_persistence: None, ..ProptestConfig::default() })]

    /// phi0 gives r = 0, so the adapted policy is the frozen one, bit for bit (§1).
    #[test]
    fn initial_adapter_reproduces_the_frozen_policy(seed in any::<u64>(), cfg_seed in any::<u64>()) {
        let mut rng = Rng::new(seed);
        let mut adapter = A::new(Config { seed: cfg_seed, ..Config::default() }).unwrap();
        let step = random_step::<N, F>(&mut rng, 0.5);
        let z0: Vec<f32> = step.iter().map(|c| c.base_logit).collect();
        let s = adapter.decide(&step).unwrap();
        prop_assert_eq!(s.logits.iter().map(|x| x.to_bits()).collect::<Vec<_>>(), z0.iter().map(|x| x.to_bits()).collect::<Vec<_>>());
        prop_assert_eq!(s.probs.iter().map(|x| x.to_bits()).collect::<Vec<_>>(), softmax_bits(&step));
        prop_assert_eq!(s.drift, 0.0);
    }

    /// With movement and STOP credit both off nothing is ever proposed, so the
    /// adapted logits equal the base logits for the whole stream.
    #[test]
    fn no_credit_no_change(seed in any::<u64>(), variant in 0u8..4) {
        let mut rng = Rng::new(seed);
        let mut cfg = lively(seed, variant, Protocol::Continual);
        cfg.ablation = Ablation { movement_credit: false, stop_credit: false, ..Ablation::FULL };
        let mut adapter = A::new(cfg).unwrap();
        for _ in 0..4 {
            adapter.begin_episode();
            for _ in 0..10 {
                let step = random_step::<N, F>(&mut rng, 0.2);
                let s = adapter.decide(&step).unwrap();
                for (zt, c) in s.logits.iter().zip(&step) {
                    prop_assert_eq!(zt.to_bits(), c.base_logit.to_bits());
                }
                let r = adapter.observe(&random_outcome(&mut rng, &step, &s.probs)).unwrap();
                prop_assert!(matches!(r.outcome, UpdateOutcome::Skipped(_)));
                prop_assert!(!r.inserted);
            }
        }
        prop_assert_eq!(adapter.memory().len(), 0);
    }

    /// Every rejected input returns its typed error and leaves the digest unchanged.
    #[test]
    fn rejected_input_changes_nothing(seed in any::<u64>(), variant in 0u8..4) {
        let mut rng = Rng::new(seed);
        let mut adapter = A::new(lively(seed, variant, Protocol::Continual)).unwrap();
        for i in 0..60 {
            // A stretch of valid stream so the state is non-trivial.
            let step = random_step::<N, F>(&mut rng, 0.3);
            let before = adapter.digest();
            // Observe without a pending decide (every other round).
            if i % 2 == 0 {
                prop_assert_eq!(adapter.observe(&Outcome::stopped(0)), Err(ObserveError::NoPendingDecision));
                prop_assert_eq!(adapter.digest(), before);
            }
            // Bad steps.
            let mut bad = step.clone();
            let j = rng.below(bad.len());
            match rng.below(5) {
                0 => bad[j].base_logit = f32::NAN,
                1 => bad[j].features[rng.below(F)] = f32::INFINITY,
                2 => bad[j].evidence[rng.below(4)] = f32::NEG_INFINITY,
                3 => {
                    bad.push(Candidate::stop(0.0, [0.0; F], [0.0; 4]));
                    bad.push(Candidate::stop(0.0, [0.0; F], [0.0; 4]));
                }
                _ => bad = (0..N + 1).map(|_| Candidate::movement(0.0, [0.0; F], [0.0; 4])).collect(),
            }
            prop_assert!(adapter.decide(&bad).is_err());
            prop_assert_eq!(adapter.decide(&[]), Err(DecideError::NoCandidates));
            prop_assert_eq!(adapter.digest(), before);

            let s = adapter.decide(&step).unwrap();
            let pending = adapter.digest();
            // Bad outcomes for the pending step.
            let move_at = step.iter().position(|c| c.kind == CandidateKind::Move);
            let stop_at = step.iter().position(|c| c.kind == CandidateKind::Stop);
            let n = step.len() as u8;
            let mut bad_outcomes = vec![Outcome::moved(n, [0.0; 4]), Outcome::stopped(u8::MAX)];
            if let Some(m) = move_at {
                bad_outcomes.push(Outcome::stopped(m as u8));
                bad_outcomes.push(Outcome::moved(m as u8, [0.0, f32::NAN, 0.0, 0.0]));
            }
            if let Some(st) = stop_at {
                bad_outcomes.push(Outcome::moved(st as u8, [0.0; 4]));
            }
            for o in &bad_outcomes {
                prop_assert!(adapter.observe(o).is_err());
                prop_assert_eq!(adapter.digest(), pending);
            }
            adapter.observe(&random_outcome(&mut rng, &step, &s.probs)).unwrap();
        }
    }

    /// A rolled-back candidate leaves the retained state (parameters, moments,
    /// step count) bit-identical; a skipped proposal too; a retained one moves it.
    #[test]
    fn rollback_is_bit_exact(seed in any::<u64>(), variant in 0u8..4) {
        let mut rng = Rng::new(seed);
        let mut adapter = A::new(lively(seed, variant, Protocol::Continual)).unwrap();
        let mut rolled = 0;
        for _ in 0..80 {
            let step = random_step::<N, F>(&mut rng, 0.2);
            let s = adapter.decide(&step).unwrap();
            let before = retained_bits(&adapter);
            let r = adapter.observe(&random_outcome(&mut rng, &step, &s.probs)).unwrap();
            match r.outcome {
                UpdateOutcome::RolledBack(_) | UpdateOutcome::Skipped(_) => {
                    rolled += 1;
                    prop_assert_eq!(retained_bits(&adapter), before);
                }
                UpdateOutcome::Retained => prop_assert_ne!(retained_bits(&adapter), before),
            }
        }
        prop_assert!(rolled > 0);
    }

    /// |V| never exceeds M; the newest entry is the interaction just inserted
    /// and, once full, the oldest is dropped.
    #[test]
    fn memory_is_a_bounded_ring(seed in any::<u64>(), variant in 0u8..4) {
        let mut rng = Rng::new(seed);
        let mut adapter = A::new(lively(seed, variant, Protocol::Continual)).unwrap();
        let mut inserted: Vec<(Vec<u32>, u8)> = Vec::new();
        for _ in 0..60 {
            let step = random_step::<N, F>(&mut rng, 0.3);
            let s = adapter.decide(&step).unwrap();
            let o = random_outcome(&mut rng, &step, &s.probs);
            let r = adapter.observe(&o).unwrap();
            if r.inserted {
                inserted.push((step.iter().map(|c| c.base_logit.to_bits()).collect(), o.action));
            }
            prop_assert!(adapter.memory().len() <= M);
            prop_assert_eq!(adapter.memory().len(), inserted.len().min(M));
            prop_assert_eq!(usize::from(r.memory_len), adapter.memory().len());
            let stored: Vec<(Vec<u32>, u8)> = adapter.memory().iter()
                .map(|e| (e.candidates.iter().map(|c| c.base_logit.to_bits()).collect(), e.action))
                .collect();
            let expect = &inserted[inserted.len().saturating_sub(M)..];
            prop_assert_eq!(&stored[..], expect);
        }
        prop_assert!(inserted.len() > M, "stream too quiet to fill the memory");
    }

    /// The current interaction is not in V while its own candidate is verified:
    /// Delta equals J(phi+) - J(phi_t) over the memory as it was before the step.
    #[test]
    fn no_self_verification(seed in any::<u64>(), variant in 0u8..4) {
        let mut rng = Rng::new(seed);
        let mut adapter = A::new(lively(seed, variant, Protocol::Continual)).unwrap();
        let mut checked = 0;
        for _ in 0..80 {
            let step = random_step::<N, F>(&mut rng, 0.2);
            let s = adapter.decide(&step).unwrap();
            let before = adapter.clone();
            let r = adapter.observe(&random_outcome(&mut rng, &step, &s.probs)).unwrap();
            if r.outcome == UpdateOutcome::Retained {
                let alpha = before.config().alpha;
                let plus = &adapter.retained().params;
                let expect = before.memory().objective(plus, alpha) - before.memory().objective(&before.retained().params, alpha);
                prop_assert_eq!(r.delta.map(f32::to_bits), Some(expect.to_bits()));
                checked += 1;
            }
        }
        prop_assert!(checked > 0);
    }

    /// EpisodeReset: every episode starts from phi0, a fresh omega and an empty V.
    #[test]
    fn episode_reset_restores_the_initial_state(seed in any::<u64>(), variant in 0u8..4) {
        let mut rng = Rng::new(seed);
        let cfg = lively(seed, variant, Protocol::EpisodeReset);
        let fresh = A::new(cfg).unwrap();
        let mut adapter = fresh.clone();
        let mut changed = 0;
        for _ in 0..6 {
            adapter.begin_episode();
            prop_assert_eq!(retained_bits(&adapter), retained_bits(&fresh));
            prop_assert_eq!(adapter.memory().len(), 0);
            for _ in 0..12 {
                let step = random_step::<N, F>(&mut rng, 0.1);
                let s = adapter.decide(&step).unwrap();
                adapter.observe(&random_outcome(&mut rng, &step, &s.probs)).unwrap();
            }
            if retained_bits(&adapter) != retained_bits(&fresh) || !adapter.memory().is_empty() {
                changed += 1;
            }
        }
        prop_assert!(changed > 0, "episodes never moved the state, so the reset was not exercised");
    }

    /// Continual keeps phi, omega and V across episode boundaries.
    #[test]
    fn continual_keeps_state_across_episodes(seed in any::<u64>()) {
        let mut rng = Rng::new(seed);
        let mut adapter = A::new(lively(seed, 0, Protocol::Continual)).unwrap();
        for _ in 0..30 {
            let step = random_step::<N, F>(&mut rng, 0.1);
            let s = adapter.decide(&step).unwrap();
            adapter.observe(&random_outcome(&mut rng, &step, &s.probs)).unwrap();
        }
        let (bits, len) = (retained_bits(&adapter), adapter.memory().len());
        adapter.begin_episode();
        prop_assert_eq!(retained_bits(&adapter), bits);
        prop_assert_eq!(adapter.memory().len(), len);
    }

    /// Export then import gives the same digest and the same future.
    #[test]
    fn state_round_trips(seed in any::<u64>(), variant in 0u8..4) {
        let mut rng = Rng::new(seed);
        let mut adapter = A::new(lively(seed, variant, Protocol::Continual)).unwrap();
        for _ in 0..25 {
            let step = random_step::<N, F>(&mut rng, 0.2);
            let s = adapter.decide(&step).unwrap();
            adapter.observe(&random_outcome(&mut rng, &step, &s.probs)).unwrap();
        }
        let step = random_step::<N, F>(&mut rng, 0.2);
        let s = adapter.decide(&step).unwrap(); // a pending decision travels too
        let mut buf = vec![0u8; adapter.state_len()];
        let blob = adapter.export_state(&mut buf).unwrap().to_vec();
        let mut copy = A::from_state(&blob).unwrap();
        prop_assert_eq!(copy.digest(), adapter.digest());
        let o = random_outcome(&mut rng, &step, &s.probs);
        prop_assert_eq!(copy.observe(&o), adapter.observe(&o));
        prop_assert_eq!(copy.digest(), adapter.digest());
    }
}

/// A finite but extreme step (base logits near ±f32::MAX) must not enter the
/// memory: its own log-probability is -inf, which would make J infinite and
/// roll back every later candidate until it is evicted.
#[test]
fn extreme_logits_do_not_poison_the_memory() {
    let cfg = Config {
        delta_a: 0.0,
        warmup: 1,
        delta_kl: 10.0,
        ..Config::default()
    };
    let mut a = Adapter::<4, 2, 3, 8>::new(cfg).unwrap();
    let normal = [
        Candidate::movement(0.3, [1.0, -0.5], [0.2; 4]),
        Candidate::movement(-0.2, [-0.7, 0.4], [-0.1; 4]),
    ];
    a.decide(&normal).unwrap();
    a.observe(&Outcome::moved(0, [1.0; 4])).unwrap();
    let extreme = [
        Candidate::movement(3e38, [0.5, 0.5], [0.0; 4]),
        Candidate::movement(-3e38, [0.1, 0.2], [0.0; 4]),
    ];
    a.decide(&extreme).unwrap();
    let r = a.observe(&Outcome::moved(1, [2.0; 4])).unwrap();
    assert!(!r.inserted, "{r:?}");
    let len = a.memory().len();
    // Later verifications still measure a finite gain.
    let mut finite_deltas = 0;
    for i in 0..6 {
        a.decide(&normal).unwrap();
        let r = a
            .observe(&Outcome::moved((i % 2) as u8, [1.5 - i as f32; 4]))
            .unwrap();
        if r.delta.is_some_and(f32::is_finite) {
            finite_deltas += 1;
        }
    }
    assert!(a.memory().len() > len);
    assert_eq!(finite_deltas, 6);
}
