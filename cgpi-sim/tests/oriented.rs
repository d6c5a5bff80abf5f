//! The `oriented` premise set (issue 19, the default), against
//! expectations derived from its premises in `agent.rs`, not from runs:
//!
//! * premise 7: every evidence view rises with progress and the safety view
//!   (Risk) falls on a revisit, by the view's gain; the earlier sets keep
//!   their raw risk, which does the opposite;
//! * premise 8: an unseen world's evidence reads lower by `unseen_level`, a
//!   seen world's does not;
//! * premises 0–5 unchanged: the frozen backbone's output on the small fixed
//!   suite is the golden value pinned for `calibrated` in `calibration.rs`
//!   (it never reads the evidence, and the random draws are the same);
//! * the fit: the seen evidence statistics of that suite are pinned, and its
//!   absolute signals fall within the calibration targets' bands.

use cgpi_core::Config;
use cgpi_sim::agent::{grounded, make_step_in, EpisodeContext, PerceptionParams, Premises, SimRng};
use cgpi_sim::eval::{builtin_suite_in, score, suite_config};
use cgpi_sim::run::{run, Method, MethodSpec, RunOptions};

/// The Risk view's gain (`VIEW_GAIN[3]` in `agent.rs`).
const RISK_GAIN: f32 = 0.5;

fn quiet(p: PerceptionParams) -> PerceptionParams {
    PerceptionParams {
        grounded_noise: 0.0,
        hypothesis_noise: 0.0,
        nuisance: 0.0,
        ..p
    }
}

#[test]
fn risk_enters_as_safety_under_oriented_and_as_risk_before() {
    let e =
        |p: &PerceptionParams, q: f32, revisit: bool| grounded(q, revisit, p, &mut SimRng::new(5));
    let oriented = quiet(PerceptionParams::oriented());
    // Same noise draw (same seed): the differences are the views' signals.
    let (fresh, again, back) = (
        e(&oriented, 1.0, false),
        e(&oriented, 1.0, true),
        e(&oriented, -1.0, false),
    );
    assert!(
        (fresh[3] - again[3] - RISK_GAIN).abs() < 1e-6,
        "{fresh:?} {again:?}"
    );
    for k in 0..4 {
        assert!(fresh[k] > back[k], "view {k} does not rise with progress");
        if k < 3 {
            assert_eq!(fresh[k], again[k], "a revisit moves view {k}");
        }
    }
    for earlier in [
        PerceptionParams::calibrated(),
        PerceptionParams::calibrated_v1(),
        PerceptionParams::original(),
    ] {
        let p = quiet(earlier);
        let (fresh, again, back) = (e(&p, 1.0, false), e(&p, 1.0, true), e(&p, -1.0, false));
        assert!((again[3] - fresh[3] - RISK_GAIN).abs() < 1e-6);
        assert!(back[3] > fresh[3], "{}: raw risk kept", p.premises);
    }
}

#[test]
fn unseen_scenes_read_lower_by_the_unseen_level() {
    let level = 0.7;
    let p = PerceptionParams {
        unseen_level: level,
        ..quiet(PerceptionParams::oriented())
    };
    let suite = builtin_suite_in(3, 4, &p, false);
    for seen in [true, false] {
        let w = suite.worlds.iter().find(|w| w.seen == seen).unwrap();
        let (_, truth) = make_step_in(
            w,
            0,
            1,
            &[0],
            &p,
            &EpisodeContext::default(),
            &mut SimRng::new(9),
        );
        let want = if seen { 0.0 } else { -level };
        assert!(
            truth.level.iter().all(|&x| (x - want).abs() < 1e-6),
            "seen {seen}: level {:?}",
            truth.level
        );
    }
    // The earlier sets have no such level, and keep the raw risk.
    for earlier in [
        Premises::Calibrated,
        Premises::CalibratedV1,
        Premises::Original,
    ] {
        assert_eq!(earlier.params().unseen_level, 0.0);
        assert!(!earlier.risk_as_safety());
    }
    assert!(Premises::Oriented.risk_as_safety());
}

/// `calibration.rs`'s golden frozen output of the calibrated world: 60
/// episodes, seed 11, seen-like houses then unseen houses.
const PINNED_SEEN: (f64, f64, f64) = (71.66666666666667, 67.73766339190193, 1.978030558427175);
const PINNED_UNSEEN: (f64, f64, f64) = (68.33333333333333, 55.914243998678614, 2.4125000099341074);

#[test]
fn the_frozen_backbone_runs_as_under_calibrated() {
    let p = PerceptionParams::oriented();
    let o = RunOptions {
        seed: 11,
        perception: p,
        horizon: 0,
    };
    let frozen = MethodSpec {
        name: "frozen".into(),
        method: Method::Frozen,
    };
    for (seen, want) in [(true, PINNED_SEEN), (false, PINNED_UNSEEN)] {
        let suite = builtin_suite_in(11, 60, &p, seen);
        let r = score(&suite, 11, &run(&suite.worlds, &suite.stream, &frozen, &o)).unwrap();
        let got = (100.0 * r.nav.sr, 100.0 * r.nav.spl, r.nav.ne);
        assert!(
            (got.0 - want.0).abs() < 1e-9
                && (got.1 - want.1).abs() < 1e-9
                && (got.2 - want.2).abs() < 1e-5,
            "seen {seen}: {got:?}"
        );
        // The normalisation is measured on seen worlds and stays finite.
        let cfg = suite_config(&suite, Config::default(), &o);
        assert!(cfg.evidence.sigma.iter().all(|s| s.is_finite() && *s > 0.0));
    }
}

/// The seen evidence statistics of the small fixed suite (60 episodes,
/// seed 11) under `oriented`, recorded from this test's run when the fit
/// was chosen: golden values, so any change to the oriented evidence shows
/// up here. (The safety view's mean, -0.46, is the negated risk bias -0.3
/// plus half the candidates' mean progress, about -0.19 as the progress
/// view shows, minus half their revisit rate.)
const PINNED_MU: [f32; 4] = [0.063063614, -0.19142704, -0.16354904, -0.45753494];
const PINNED_SIGMA: [f32; 4] = [1.3577236, 1.3424053, 1.4654002, 1.3050768];

#[test]
fn oriented_evidence_statistics_on_a_small_fixed_suite_are_pinned() {
    let p = PerceptionParams::oriented();
    let o = RunOptions {
        seed: 11,
        perception: p,
        horizon: 0,
    };
    let suite = builtin_suite_in(11, 60, &p, false);
    let stats = suite_config(&suite, Config::default(), &o).evidence;
    eprintln!("mu {:?} sigma {:?}", stats.mu, stats.sigma);
    for k in 0..4 {
        assert!(
            (stats.mu[k] - PINNED_MU[k]).abs() < 1e-5
                && (stats.sigma[k] - PINNED_SIGMA[k]).abs() < 1e-5,
            "seen statistics mu {:?} sigma {:?}",
            stats.mu,
            stats.sigma
        );
    }
}

/// Independent bounds, not golden values (these runs adapt, so they
/// depend on the core's arithmetic): on the small fixed suite the oriented
/// default's absolute signals fall within all four evidence targets' bands
/// (CPC 0.30 and 0.41 ± 0.05, WUR 31.2 % and 24.4 % ± 5 points; recorded
/// when the fit was chosen: 0.293 / 28.8 % and 0.413 / 27.3 %), and the
/// observed grounded evidence ranks moves better than the pre-action
/// hypothesis.
#[test]
fn the_absolute_signals_meet_their_rank_and_sign_targets_on_the_small_suite() {
    let p = PerceptionParams::oriented();
    let o = RunOptions {
        seed: 11,
        perception: p,
        horizon: 0,
    };
    let suite = builtin_suite_in(11, 60, &p, false);
    let cfg = suite_config(&suite, Config::default(), &o);
    let signal = |name: &str| {
        let spec = cgpi_sim::eval::all_methods(cfg)
            .into_iter()
            .find(|m| m.name == name)
            .unwrap();
        let r = score(&suite, 11, &run(&suite.worlds, &suite.stream, &spec, &o)).unwrap();
        (r.cpc.unwrap(), 100.0 * r.wur.unwrap())
    };
    let (h_cpc, h_wur) = signal("signal-absolute-hypothesis");
    let (g_cpc, g_wur) = signal("signal-grounded-evidence");
    eprintln!("hypothesis {h_cpc} / {h_wur} %, grounded {g_cpc} / {g_wur} %");
    assert!((h_cpc - 0.30).abs() <= 0.05, "hypothesis CPC {h_cpc}");
    assert!((g_cpc - 0.41).abs() <= 0.05, "grounded CPC {g_cpc}");
    assert!((h_wur - 31.2).abs() <= 5.0, "hypothesis WUR {h_wur}");
    assert!((g_wur - 24.4).abs() <= 5.0, "grounded WUR {g_wur}");
    assert!(g_cpc > h_cpc, "{g_cpc} <= {h_cpc}");
}
