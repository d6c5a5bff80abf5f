//! The closed-loop simulator: seeded runs reproduce exactly, the
//! counterfactual probe leaves the main run untouched.

use cgpi_core::Config;
use cgpi_sim::agent::PerceptionParams;
use cgpi_sim::eval::{builtin_suite, suite_config};
use cgpi_sim::run::{run, Method, MethodSpec, RunOptions};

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
