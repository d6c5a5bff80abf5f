//! `#[serde(rename_all = "snake_case")]` on the core enums gives TOML, JSON
//! export and reports one spelling, and changes no postcard byte: postcard
//! writes a variant as its index (a varint), never its name. Checked against
//! the indices by hand (declaration order), for every renamed enum, and for
//! a data-carrying variant with its payload.

use cgpi_core::{
    CandidateKind, CreditKind, Protocol, RollbackReason, SignalVariant, SkipReason, UpdateOutcome,
};

fn bytes<T: serde::Serialize>(v: &T) -> Vec<u8> {
    let mut buf = [0u8; 16];
    postcard::to_slice(v, &mut buf).unwrap().to_vec()
}

#[test]
fn renamed_enums_keep_their_postcard_bytes() {
    assert_eq!(bytes(&CandidateKind::Move), [0]);
    assert_eq!(bytes(&CandidateKind::Stop), [1]);
    assert_eq!(bytes(&SignalVariant::AbsoluteHypothesis), [0]);
    assert_eq!(bytes(&SignalVariant::GroundedEvidence), [1]);
    assert_eq!(bytes(&SignalVariant::RelativeHypothesis), [2]);
    assert_eq!(bytes(&SignalVariant::Cgpi), [3]);
    assert_eq!(bytes(&Protocol::Continual), [0]);
    assert_eq!(bytes(&Protocol::EpisodeReset), [1]);
    assert_eq!(bytes(&CreditKind::Movement), [0]);
    assert_eq!(bytes(&CreditKind::Stop), [1]);
    assert_eq!(bytes(&SkipReason::Disabled), [0]);
    assert_eq!(bytes(&SkipReason::WeakCredit), [1]);
    assert_eq!(bytes(&SkipReason::Drifted), [2]);
    assert_eq!(bytes(&RollbackReason::NonFinite), [0]);
    assert_eq!(bytes(&RollbackReason::Warmup), [1]);
    assert_eq!(bytes(&RollbackReason::Verification), [2]);
    assert_eq!(bytes(&RollbackReason::CandidateKl), [3]);
    // Outcome tag, then the reason's tag.
    assert_eq!(bytes(&UpdateOutcome::Skipped(SkipReason::Drifted)), [0, 2]);
    assert_eq!(bytes(&UpdateOutcome::Retained), [1]);
    assert_eq!(
        bytes(&UpdateOutcome::RolledBack(RollbackReason::CandidateKl)),
        [2, 3]
    );
}
