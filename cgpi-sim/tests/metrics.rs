//! The navigation metrics and diagnostics of `docs/METHOD.md` §7 against
//! trajectories computed by hand.

use cgpi_sim::metrics::{
    episode, mean_ci95, running_mean, t975, Aggregate, CandidateGamma, Ci95, Counterfactual,
    EpisodeMetrics, MetricsError, SUCCESS_RADIUS_M,
};

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

#[track_caller]
fn assert_close(a: f64, b: f64) {
    assert!(close(a, b, 1e-12), "{a} != {b}");
}

#[test]
fn three_metre_rule_is_strict() {
    assert_eq!(SUCCESS_RADIUS_M, 3.0);
    // Start 8 m from the goal, two edges of 2.5 m each, ends exactly 3.0 m away.
    let m = episode(&[8.0, 5.5, 3.0], &[2.5, 2.5], 8.0).unwrap();
    assert_eq!(m.ne, 3.0);
    assert!(!m.success, "NE = 3.0 m is a failure");
    assert!(!m.oracle_success, "no node strictly within 3 m");
    assert_eq!(m.spl, 0.0);
    // Ends at 2.99 m: success.
    let m = episode(&[8.0, 5.5, 2.99], &[2.5, 2.51], 5.01).unwrap();
    assert_eq!(m.ne, 2.99);
    assert!(m.success);
    assert!(m.oracle_success);
    // TL = 5.01 = l: SPL 1.
    assert_close(m.tl, 5.01);
    assert_close(m.spl, 1.0);
}

#[test]
fn oracle_success_passes_then_leaves() {
    // Start 6 m away; passes 1.5 m from the goal, then walks off to 7 m.
    let m = episode(&[6.0, 4.0, 1.5, 4.5, 7.0], &[2.0, 2.5, 3.0, 2.5], 4.5).unwrap();
    assert_eq!(m.ne, 7.0);
    assert!(!m.success);
    assert!(m.oracle_success);
    assert_eq!(m.spl, 0.0);
    assert_close(m.tl, 10.0);
    assert_eq!(m.moves, 4);
    // Passing exactly 3.0 m away does not count.
    let m = episode(&[6.0, 3.0, 6.0], &[3.0, 3.0], 6.0).unwrap();
    assert!(!m.oracle_success);
    // The start itself counts, the final node too.
    assert!(episode(&[2.0, 5.0], &[3.0], 0.0).unwrap().oracle_success);
    assert!(episode(&[5.0, 2.0], &[3.0], 3.0).unwrap().oracle_success);
}

#[test]
fn spl_takes_the_max() {
    // Longer than the shortest path: l / TL = 6 / (2 + 3 + 3 + 4) = 0.5.
    let m = episode(&[7.0, 5.0, 4.0, 3.5, 1.0], &[2.0, 3.0, 3.0, 4.0], 6.0).unwrap();
    assert!(m.success);
    assert_close(m.tl, 12.0);
    assert_close(m.spl, 0.5);
    // Stopping early within 3 m: TL = 4 < l = 6.5, the term is 1, not 6.5 / 4.
    let m = episode(&[6.5, 4.5, 2.5], &[2.0, 2.0], 6.5).unwrap();
    assert!(m.success);
    assert_close(m.tl, 4.0);
    assert_eq!(m.spl, 1.0);
    // l = 0 and TL = 0: the term is the success.
    let m = episode(&[0.0], &[], 0.0).unwrap();
    assert!(m.success);
    assert_eq!(m.tl, 0.0);
    assert_eq!(m.spl, 1.0);
    // (Inconsistent inputs, but the rule must not divide 0 by 0.)
    let m = episode(&[4.0], &[], 0.0).unwrap();
    assert!(!m.success);
    assert_eq!(m.spl, 0.0);
    // l = 0 and the agent wandered: 0 / TL = 0.
    let m = episode(&[0.0, 2.0, 0.0], &[2.0, 2.0], 0.0).unwrap();
    assert!(m.success);
    assert_eq!(m.spl, 0.0);
    // Failure with no move and a goal 4 m away.
    let m = episode(&[4.0], &[], 4.0).unwrap();
    assert!(!m.success);
    assert_eq!((m.tl, m.spl, m.moves), (0.0, 0.0, 0));
}

#[test]
fn tl_sums_the_edges() {
    let m = episode(&[9.0, 8.0, 7.0, 8.0, 6.0], &[1.25, 0.5, 2.0, 3.75], 9.0).unwrap();
    assert_close(m.tl, 7.5);
    assert_eq!(m.moves, 4);
}

#[test]
fn bad_inputs_are_refused() {
    assert_eq!(episode(&[], &[], 1.0), Err(MetricsError::EmptyTrajectory));
    assert_eq!(
        episode(&[3.0, 2.0], &[], 1.0),
        Err(MetricsError::EdgeCount { nodes: 2, edges: 0 })
    );
    assert_eq!(
        episode(&[3.0], &[1.0], 1.0),
        Err(MetricsError::EdgeCount { nodes: 1, edges: 1 })
    );
    assert!(matches!(
        episode(&[3.0, f64::NAN], &[1.0], 1.0),
        Err(MetricsError::BadValue {
            what: "goal_dists",
            index: 1,
            ..
        })
    ));
    assert!(matches!(
        episode(&[3.0, 2.0], &[-1.0], 1.0),
        Err(MetricsError::BadValue {
            what: "edge_lengths",
            index: 0,
            ..
        })
    ));
    assert!(matches!(
        episode(&[3.0], &[], f64::INFINITY),
        Err(MetricsError::BadValue {
            what: "shortest",
            ..
        })
    ));
    let e = episode(&[3.0, 2.0], &[], 1.0).unwrap_err();
    assert_eq!(
        e.to_string(),
        "2 visited nodes need 1 traversed edges, got 0"
    );
}

#[test]
fn aggregates_over_episodes() {
    let eps: Vec<EpisodeMetrics> = [
        // NE 1, success, TL 4, l 4 -> SPL 1.
        (vec![5.0, 3.0, 1.0], vec![2.0, 2.0], 4.0),
        // NE 7, fail, oracle (1.5), TL 10.
        (vec![6.0, 4.0, 1.5, 4.5, 7.0], vec![2.0, 2.5, 3.0, 2.5], 4.5),
        // NE 1, success, TL 12, l 6 -> SPL 0.5.
        (vec![7.0, 5.0, 4.0, 3.5, 1.0], vec![2.0, 3.0, 3.0, 4.0], 6.0),
        // NE 3, fail, TL 0.
        (vec![3.0], vec![], 3.0),
    ]
    .iter()
    .map(|(d, e, l)| episode(d, e, *l).unwrap())
    .collect();
    let a = Aggregate::of(&eps).unwrap();
    assert_eq!(a.episodes, 4);
    assert_close(a.ne, (1.0 + 7.0 + 1.0 + 3.0) / 4.0);
    assert_close(a.sr, 0.5);
    assert_close(a.osr, 0.75);
    assert_close(a.tl, (4.0 + 10.0 + 12.0 + 0.0) / 4.0);
    assert_close(a.spl, (1.0 + 0.0 + 0.5 + 0.0) / 4.0);
    assert_eq!(
        a.render(),
        "4 episodes: NE 3.00 m, SR 50.0%, OSR 75.0%, TL 6.50 m, SPL 37.5%"
    );
    assert_eq!(Aggregate::of(&[]), None);
    let json = serde_json::to_value(&a).unwrap();
    assert_eq!(json["sr"], 0.5);
    assert_eq!(json["episodes"], 4);
}

#[test]
fn running_mean_by_hand() {
    assert_eq!(
        running_mean(&[1.0, 0.0, 1.0, 1.0]),
        vec![1.0, 0.5, 2.0 / 3.0, 0.75]
    );
    assert!(running_mean(&[]).is_empty());
}

#[test]
fn counterfactual_by_hand() {
    let c = |gamma: f64, retained: bool| CandidateGamma { gamma, retained };
    let cands = [
        // Retained: gammas 2, -1, 0, 3 -> AIR 2/4, AIG 4/4 = 1.
        c(2.0, true),
        c(-1.0, true),
        c(0.0, true),
        c(3.0, true),
        // Rolled back: -2, 0, 1 -> RP 1/3.
        c(-2.0, false),
        c(0.0, false),
        c(1.0, false),
        // Left out.
        c(f64::NAN, true),
    ];
    let cf = Counterfactual::of(&cands);
    assert_eq!((cf.retained, cf.rolled_back, cf.non_finite), (4, 3, 1));
    assert_close(cf.air.unwrap(), 0.5);
    assert_close(cf.aig.unwrap(), 1.0);
    assert_close(cf.rp.unwrap(), 1.0 / 3.0);

    // Empty denominators.
    let only_rb = Counterfactual::of(&[c(-0.5, false)]);
    assert_eq!((only_rb.air, only_rb.aig), (None, None));
    assert_eq!(only_rb.rp, Some(1.0));
    let only_ret = Counterfactual::of(&[c(-0.5, true)]);
    assert_eq!(only_ret.air, Some(0.0));
    assert_eq!(only_ret.aig, Some(-0.5));
    assert_eq!(only_ret.rp, None);
    let none = Counterfactual::of(&[]);
    assert_eq!((none.air, none.aig, none.rp), (None, None, None));
    let json = serde_json::to_value(&none).unwrap();
    assert!(json["air"].is_null());
}

#[test]
fn mean_ci95_by_hand() {
    // [1,2,3,4]: mean 2.5, s = sqrt(5/3) = 1.290994, t(3) = 3.182446,
    // half = 3.182446 * 1.290994 / 2 = 2.054260.
    let (m, h) = mean_ci95(&[1.0, 2.0, 3.0, 4.0]);
    assert_close(m, 2.5);
    assert!(close(h, 2.054260, 1e-6), "{h}");
    // [10, 12]: mean 11, s = sqrt(2), t(1) = 12.706205, half = 12.706205.
    let (m, h) = mean_ci95(&[10.0, 12.0]);
    assert_close(m, 11.0);
    assert!(close(h, 12.706205, 1e-6), "{h}");
    // Constant samples: half 0.
    assert_eq!(mean_ci95(&[0.3, 0.3, 0.3]), (0.3, 0.0));
    // 40 samples 0,1,0,1,...: mean 0.5, s^2 = 40 * 0.25 / 39, t = 1.96 (df 39 > 30).
    let xs: Vec<f64> = (0..40).map(|i| (i % 2) as f64).collect();
    let (m, h) = mean_ci95(&xs);
    assert_close(m, 0.5);
    // t_{0.975, 39} = 2.0227 (published, four decimals).
    let expect = 2.0227 * (10.0f64 / 39.0).sqrt() / 40f64.sqrt();
    assert!(close(h, expect, 1e-4), "{h} vs {expect}");
    // n < 2.
    let (m, h) = mean_ci95(&[4.0]);
    assert_eq!(m, 4.0);
    assert!(h.is_nan());
    let (m, h) = mean_ci95(&[]);
    assert!(m.is_nan() && h.is_nan());
}

/// `t_{0.975, df}` against published two-sided 95% quantiles (NIST/SEMATECH
/// e-Handbook of Statistical Methods, table 1.3.6.7.2, three decimals).
#[test]
fn t_quantiles_match_published_values() {
    assert!(t975(0).is_nan());
    for (df, published) in [
        (1, 12.706),
        (2, 4.303),
        (3, 3.182),
        (10, 2.228),
        (30, 2.042),
        (39, 2.023),
        (40, 2.021),
        (60, 2.000),
        (100, 1.984),
    ] {
        let t = t975(df);
        assert!((t - published).abs() < 6e-4, "df {df}: {t} vs {published}");
    }
    // The normal quantile 1.959964 is the limit.
    assert!((t975(100_000) - 1.959964).abs() < 1e-4);
}

#[test]
fn ci95_serialises_none_for_nan() {
    let one = Ci95::of(&[0.4]);
    assert_eq!(one.n, 1);
    assert_eq!(one.mean, Some(0.4));
    assert_eq!(one.half_width, None);
    let json = serde_json::to_string(&one).unwrap();
    assert_eq!(json, r#"{"n":1,"mean":0.4,"half_width":null}"#);
    assert_eq!(Ci95::of(&[]).to_string(), "n/a");
    assert_eq!(
        Ci95::of(&[1.0, 2.0, 3.0, 4.0]).to_string(),
        "2.5000 ± 2.0543"
    );
}
