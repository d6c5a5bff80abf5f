//! The benchmark's full step (`benches/step.rs`: reference dimensions, a
//! full memory, a proposal and its verification) and its `decide`, run a
//! given number of times, for instruction counts that do not depend on the
//! machine's load:
//!
//! ```text
//! cargo build --release -p cgpi-core --example step_count
//! valgrind --tool=callgrind --toggle-collect='*step_count::measured_*' \
//!     target/release/examples/step_count 100
//! ```
//!
//! prints the digest of the stepped adapter (the same on every code path)
//! and the code path (`CGPI_ISA=baseline` forces the baseline one); the
//! instructions per full step are callgrind's total over 100 calls of
//! `measured_full_step` (and of `measured_decide`) divided by 100.
//! `step_count 20000 --time` also prints the wall-clock minimum and median
//! per call (the minimum is the figure that survives a loaded machine).

use std::io::Write as _;

use cgpi_core::profile::ReferenceAdapter;
use cgpi_core::{Candidate, Config, Outcome};

const N: usize = 16;
const F: usize = 16;

/// The bench's generator (`benches/step.rs`), so the same inputs.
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

#[inline(never)]
fn measured_full_step(a: &mut ReferenceAdapter, s: &[Candidate<F>], o: &Outcome) -> u64 {
    a.decide(s).map(|_| ()).ok();
    match a.observe(o) {
        Ok(r) => u64::from(r.delta.is_some()),
        Err(_) => 0,
    }
}

#[inline(never)]
fn measured_decide(a: &mut ReferenceAdapter, s: &[Candidate<F>]) -> usize {
    a.decide(s).map(|s| s.probs.len()).unwrap_or(0)
}

fn main() {
    let calls: u32 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(100);
    let cfg = Config {
        delta_a: 0.0,
        delta_kl: 10.0,
        ..Config::default()
    };
    let mut adapter = ReferenceAdapter::new(cfg).expect("config");
    let mut rng = Lcg(42);
    while adapter.memory().len() < adapter.memory().capacity() {
        let s = step(&mut rng);
        adapter.decide(&s).expect("decide");
        adapter
            .observe(&Outcome::moved(0, [1.0, 0.5, 0.5, 0.0]))
            .expect("observe");
    }
    let s = step(&mut rng);
    let outcome = Outcome::moved(3, [1.5, 1.0, 0.5, -0.5]);
    let mut verified = 0;
    let mut last = adapter.clone();
    for _ in 0..calls {
        let mut a = adapter.clone();
        verified += measured_full_step(&mut a, &s, &outcome);
        last = a;
    }
    let mut probs = 0;
    let mut a = adapter.clone();
    for _ in 0..calls {
        probs += measured_decide(&mut a, &s);
    }
    if std::env::args().nth(2).as_deref() == Some("--time") {
        // Wall-clock per call, the minimum and the median over `calls`
        // calls: on a loaded machine the minimum is the call nobody
        // interrupted (criterion's mean is not).
        let summary = |mut t: Vec<f64>| {
            t.sort_by(f64::total_cmp);
            (t[0], t[t.len() / 2])
        };
        let mut full = Vec::new();
        let mut decide = Vec::new();
        for _ in 0..calls {
            let mut a = adapter.clone();
            let start = std::time::Instant::now();
            std::hint::black_box(measured_full_step(&mut a, &s, &outcome));
            full.push(start.elapsed().as_secs_f64() * 1e6);
            let start = std::time::Instant::now();
            std::hint::black_box(measured_decide(&mut a, &s));
            decide.push(start.elapsed().as_secs_f64() * 1e6);
        }
        let ((full_min, full_median), (decide_min, decide_median)) =
            (summary(full), summary(decide));
        // A closed stdout (`| head -0`) ends the run quietly, not in a panic.
        if writeln!(
            std::io::stdout(),
            "{}: full step min {full_min:.2} us median {full_median:.2} us; decide min {decide_min:.3} us median {decide_median:.3} us",
            cgpi_core::isa::active().name()
        )
        .is_err()
        {
            return;
        }
    }
    let _ = writeln!(
        std::io::stdout(),
        "{} {calls} full steps ({verified} verified), {calls} decides ({probs} probabilities); digest {:016x}",
        cgpi_core::isa::active().name(),
        last.digest()
    );
}
