//! Prints the memory cost of the adapter for both profiles.
//!
//! Run: `cargo run -p cgpi-core --example sizes`.

use cgpi_core::{Adapter, Candidate, Config, MemoryEntry, Outcome, Params};
use core::mem::size_of;

/// The largest state: a full memory of full steps and a pending full step.
fn fill<const N: usize, const F: usize, const H: usize, const M: usize>(
    a: &mut Adapter<N, F, H, M>,
) {
    let step: Vec<Candidate<F>> = (0..N)
        .map(|j| Candidate::movement(j as f32, [0.5; F], [0.1; 4]))
        .collect();
    while a.memory().len() < M {
        a.decide(&step).expect("valid step");
        a.observe(&Outcome::moved(0, [3.0; 4]))
            .expect("valid outcome");
    }
    a.decide(&step).expect("valid step");
}

fn row<const N: usize, const F: usize, const H: usize, const M: usize>(name: &str) {
    let mut a = Adapter::<N, F, H, M>::new(Config::default()).expect("default config is valid");
    let fresh = a.state_len();
    fill(&mut a);
    println!(
        "{name:<10} N={N:<3} F={F:<3} H={H:<3} M={M:<4} size_of adapter {:>7} B | params {:>5} B ({} scalars) | memory entry {:>5} B | state blob {:>6} B fresh, {:>6} B full",
        size_of::<Adapter<N, F, H, M>>(),
        size_of::<Params<F, H>>(),
        Params::<F, H>::LEN,
        size_of::<MemoryEntry<N, F>>(),
        fresh,
        a.state_len(),
    );
}

fn main() {
    use cgpi_core::profile::{firmware as fw, reference as rf};
    row::<{ rf::N }, { rf::F }, { rf::H }, { rf::M }>("reference");
    row::<{ fw::N }, { fw::F }, { fw::H }, { fw::M }>("firmware");
    println!(
        "wire frames: reference request {} B, response {} B, state blob max {} B (PutState holds its largest part, {} B); firmware request {} B, response {} B, state blob max {} B (largest part {} B)",
        rf::RX,
        rf::TX,
        rf::STATE,
        rf::STATE_PART,
        fw::RX,
        fw::TX,
        fw::STATE,
        fw::STATE_PART,
    );
}
