//! NaN outputs are canonical: hardware differs in the sign and payload of a
//! NaN it produces (x86-64 `0xffc00000`, Cortex-M4F `0x7fc00000`), so every
//! reported NaN must be `f32::NAN` exactly for host and device to agree bit
//! for bit. The stream below (shared with the firmware benchmark) has steps
//! with base logits near `±f32::MAX`, which produce NaN credit-verification
//! gains and NaN gradients.

use cgpi_core::profile::FirmwareAdapter;
use cgpi_core::Candidate;
use cgpi_tests::stream::{lively_config, Stream};

#[test]
fn every_reported_nan_is_canonical() {
    let mut adapter = FirmwareAdapter::new(lively_config()).unwrap();
    let mut s = Stream::new(77);
    let mut buf = [Candidate::movement(0.0, [0.0; 8], [0.0; 4]); 8];
    let mut nans = 0;
    let mut check = |x: f32| {
        if x.is_nan() {
            nans += 1;
            assert_eq!(x.to_bits(), f32::NAN.to_bits());
        }
    };
    for i in 0..600 {
        if i % 10 == 0 {
            adapter.begin_episode();
        }
        let n = s.step(&mut buf);
        let scores = adapter.decide(&buf[..n]).unwrap();
        scores
            .logits
            .iter()
            .chain(&scores.probs)
            .copied()
            .for_each(&mut check);
        check(scores.drift);
        let r = adapter
            .observe(&s.outcome(&buf[..n], &scores.probs))
            .unwrap();
        for x in [r.credit, r.clipped_credit, r.drift]
            .into_iter()
            .chain(r.delta)
            .chain(r.candidate_drift)
        {
            check(x);
        }
    }
    assert!(
        nans > 0,
        "the stream produced no NaN output, so nothing was checked"
    );
}
