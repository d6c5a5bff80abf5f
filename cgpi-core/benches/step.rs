//! One full CGPI step at the reference dimensions (N = F = H = 16, M = 64):
//! `decide` + `observe` with a proposal and a verification over a full memory.
//!
//! Run: `cargo bench -p cgpi-core --bench step`.

use cgpi_core::profile::ReferenceAdapter;
use cgpi_core::{Candidate, Config, Outcome, UpdateOutcome};
use criterion::{black_box, criterion_group, criterion_main, Criterion};

const N: usize = 16;
const F: usize = 16;

struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f32 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 40) as f32 / 16_777_216.0) * 2.0 - 1.0
    }
}

fn step(rng: &mut Lcg) -> Vec<Candidate<F>> {
    (0..N)
        .map(|j| {
            let f: [f32; F] = core::array::from_fn(|_| rng.next());
            let h: [f32; 4] = core::array::from_fn(|_| rng.next());
            if j == N - 1 {
                Candidate::stop(rng.next(), f, h)
            } else {
                Candidate::movement(rng.next() * 2.0, f, h)
            }
        })
        .collect()
}

fn full_step(c: &mut Criterion) {
    // Verification on, candidate-KL loose enough not to matter, every
    // interaction strong enough to be proposed and inserted.
    let cfg = Config {
        delta_a: 0.0,
        delta_kl: 10.0,
        ..Config::default()
    };
    let mut adapter = ReferenceAdapter::new(cfg).unwrap();
    let mut rng = Lcg(42);
    while adapter.memory().len() < adapter.memory().capacity() {
        let s = step(&mut rng);
        adapter.decide(&s).unwrap();
        adapter
            .observe(&Outcome::moved(0, [1.0, 0.5, 0.5, 0.0]))
            .unwrap();
    }
    let s = step(&mut rng);
    let outcome = Outcome::moved(3, [1.5, 1.0, 0.5, -0.5]);
    // The measured step must really propose and verify.
    let mut probe = adapter.clone();
    probe.decide(&s).unwrap();
    let r = probe.observe(&outcome).unwrap();
    assert!(r.outcome.proposed() && r.delta.is_some(), "{r:?}");
    assert!(!matches!(r.outcome, UpdateOutcome::Skipped(_)));

    c.bench_function(
        "full step N=F=H=16 M=64 (decide + observe, proposal + verification)",
        |b| {
            b.iter_batched_ref(
                || adapter.clone(),
                |a| {
                    a.decide(black_box(&s)).unwrap();
                    black_box(a.observe(black_box(&outcome)).unwrap())
                },
                criterion::BatchSize::LargeInput,
            )
        },
    );
    c.bench_function("decide only N=F=H=16", |b| {
        let mut a = adapter.clone();
        b.iter(|| black_box(a.decide(black_box(&s)).unwrap()))
    });
}

criterion_group!(benches, full_step);
criterion_main!(benches);
