//! The closed-loop simulator: seeded runs reproduce exactly, the
//! counterfactual probe leaves the main run untouched, its `phi+` is the
//! core's own.

use cgpi_core::{Config, Outcome, UpdateOutcome};
use cgpi_sim::agent::{grounded, make_step, PerceptionParams, SimRng, SimWorld};
use cgpi_sim::eval::{builtin_suite, suite_config};
use cgpi_sim::run::{candidate_params, run, Method, MethodSpec, RunOptions, SimAdapter};

fn opts(seed: u64, horizon: u32) -> RunOptions {
    RunOptions {
        seed,
        perception: PerceptionParams::default(),
        horizon,
    }
}

fn cgpi_spec(suite: &cgpi_sim::eval::Suite, o: &RunOptions) -> MethodSpec {
    MethodSpec {
        name: "cgpi".into(),
        method: Method::Cgpi(suite_config(suite, Config::default(), o)),
    }
}

#[test]
fn seeded_runs_reproduce_exactly() {
    let suite = builtin_suite(4, 40, &PerceptionParams::default());
    let o = opts(4, 3);
    let spec = cgpi_spec(&suite, &o);
    let a = serde_json::to_string(&run(&suite.worlds, &suite.stream, &spec, &o)).unwrap();
    let b = serde_json::to_string(&run(&suite.worlds, &suite.stream, &spec, &o)).unwrap();
    assert_eq!(a, b);
    // A rebuilt suite from the same seed is the same suite.
    let again = builtin_suite(4, 40, &PerceptionParams::default());
    let c = serde_json::to_string(&run(&again.worlds, &again.stream, &spec, &o)).unwrap();
    assert_eq!(a, c);
    // Another seed is another run.
    let other = builtin_suite(5, 40, &PerceptionParams::default());
    let d = serde_json::to_string(&run(&other.worlds, &other.stream, &spec, &opts(5, 3))).unwrap();
    assert_ne!(a, d);
}

#[test]
fn the_counterfactual_probe_leaves_the_main_run_untouched() {
    let suite = builtin_suite(6, 60, &PerceptionParams::default());
    let with = run(
        &suite.worlds,
        &suite.stream,
        &cgpi_spec(&suite, &opts(6, 3)),
        &opts(6, 3),
    );
    let without = run(
        &suite.worlds,
        &suite.stream,
        &cgpi_spec(&suite, &opts(6, 0)),
        &opts(6, 0),
    );
    assert!(
        !with.counterfactual.is_empty(),
        "no counterfactual sample was taken"
    );
    assert!(without.counterfactual.is_empty());
    assert_eq!(
        serde_json::to_string(&with.episodes).unwrap(),
        serde_json::to_string(&without.episodes).unwrap()
    );
    assert_eq!(
        serde_json::to_string(&with.summary).unwrap(),
        serde_json::to_string(&without.summary).unwrap()
    );
    assert_eq!(with.credit_progress.len(), without.credit_progress.len());
}

#[test]
fn the_probe_recomputes_the_cores_own_candidate() {
    let suite = builtin_suite(7, 30, &PerceptionParams::default());
    let o = opts(7, 0);
    let Method::Cgpi(cfg) = cgpi_spec(&suite, &o).method else {
        unreachable!()
    };
    let mut adapter = SimAdapter::new(cfg).unwrap();
    let world: &SimWorld = &suite.worlds[0];
    let (mut checked, mut rng) = (0, SimRng::new(1));
    for (_, ep) in suite.stream.iter().filter(|(w, _)| *w == 0) {
        adapter.begin_episode();
        let mut u = ep.start;
        let mut visited = vec![u];
        for _ in 0..ep.step_cap {
            let (cands, truth) = make_step(world, u, ep.goal, &visited, &o.perception, &mut rng);
            let before = adapter.clone();
            let s = adapter.decide(&cands).unwrap();
            let j = s
                .probs
                .iter()
                .enumerate()
                .fold((0, -1.0), |b, (i, &p)| if p > b.1 { (i, p) } else { b })
                .0;
            let Some(v) = truth.targets[j] else { break };
            let e = grounded(
                truth.progress[j],
                visited.contains(&v),
                &o.perception,
                &mut rng,
            );
            let r = adapter.observe(&Outcome::moved(j as u8, e)).unwrap();
            if r.outcome == UpdateOutcome::Retained {
                let plus = candidate_params(&before, &cands, j, r.clipped_credit).unwrap();
                let bits =
                    |p: &cgpi_core::Params<8, 8>| p.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&plus), bits(&adapter.retained().params));
                checked += 1;
            }
            u = v;
            visited.push(v);
        }
    }
    assert!(checked > 0, "no retention to check");
}
