//! Calibration of the simulated world and backbone to the published
//! baselines (issues 11 and 19), never of CGPI.
//!
//! Owns: the calibration targets (with the paper tables they come from),
//! the measurements behind them on tuning worlds, the seeded searches that
//! chose [`PerceptionParams::calibrated`] ([`search`]) and
//! [`PerceptionParams::oriented`] ([`search_oriented`], evidence stages
//! only, on issue 19's four evidence targets), and the predictions reported
//! beside them. Must not touch: CGPI's configuration (every CGPI run uses
//! `Config::default()` with the suite's seen statistics), the metrics'
//! definitions, the loop.
//!
//! Tuning worlds only: generated houses with the tuning seeds
//! [`TUNING_SEEDS`] (disjoint from every reported seed) and Room-to-Room
//! *train* episodes on the 61 train scans. R2R val_seen is for reporting,
//! never for fitting.
//!
//! The search ([`search`]) is staged, because the targets separate: the
//! frozen backbone's seen SR/SPL depend only on `backbone_noise` and
//! `misread`; Tent's change mostly on the backbone's `confidence` (seen
//! worlds have no STOP bias, so the frozen seen figures do not move with
//! it); the unseen SR/SPL on `shift`, `stop_bias` and `unseen_misread`; the grounded
//! evidence's CPC mostly on `grounded_noise` (the common-mode `nuisance` is tied to
//! it by premise); the absolute hypothesis's CPC mostly on `hypothesis_noise` and
//! `hypothesis_share`. Each
//! stage is a small grid, scored by the squared distance to its targets in
//! target-tolerance units, summed over every tuning source.
//!
//! The two evidence stages are coupled: the evidence is normalised by the
//! seen worlds' statistics of *all* of it (`run::seen_statistics`, docs/METHOD.md
//! §2), so the hypothesis parameters move the normalised grounded evidence
//! too, and the grounded noise (with the nuisance tied to it) moves the
//! hypothesis. A single pass fitted `grounded_noise` under the start's
//! hypothesis parameters and then left the grounded CPC on generated houses
//! at 0.354, outside its band, once stage D had changed them. So stages C
//! and D score the same joint loss (both absolute signals' CPC,
//! [`EVIDENCE_KEYS`]) and alternate, up to [`EVIDENCE_ROUNDS`] rounds,
//! until a round leaves the parameters where it found them.

use cgpi_core::Config;
use serde::Serialize;

use crate::agent::{PerceptionParams, Premises};
use crate::eval::{
    all_methods, builtin_suite_in, score, suite_config, EmptySuite, Mp3dData, Suite,
};
use crate::metrics::Ci95;
use crate::run::{run, Method, MethodSpec, RunOptions};

/// Where [`search`] starts: the calibrated premises' first guess, written
/// down before any fitting. The search overwrites every field it fits;
/// `domain_jitter` stays as here, `unseen_noise` is fixed to 0 in stage B.
pub const SEARCH_START: PerceptionParams = PerceptionParams {
    premises: Premises::Calibrated,
    shift: 1.0,
    stop_bias: 1.0,
    backbone_noise: 0.5,
    hypothesis_noise: 0.8,
    grounded_noise: 0.5,
    confidence: 3.0,
    unseen_noise: 0.2,
    domain_jitter: 0.3,
    nuisance: 0.5,
    hypothesis_share: 1.0,
    misread: 0.1,
    unseen_misread: 0.05,
    unseen_level: 0.0,
};

/// Seeds of the generated tuning houses and of the R2R-train samples.
pub const TUNING_SEEDS: [u64; 3] = [101, 102, 103];

/// One published figure the simulator is calibrated to.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Target {
    /// Key of the measured quantity ([`Measured::get`]).
    pub key: &'static str,
    pub what: &'static str,
    /// The published value (SR/SPL in percent, CPC as a correlation).
    pub published: f64,
    /// The value aimed at (for the Tent rows: the change, 0).
    pub aim: f64,
    /// Met when `|measured - aim| <= tolerance`.
    pub tolerance: f64,
    pub source: &'static str,
}

/// The targets: issue 11's eight, then issue 19's two on the absolute
/// signals' sign (their wrong-update rate).
pub const TARGETS: [Target; 10] = [
    Target {
        key: "frozen_seen_sr",
        what: "frozen SR, seen-like worlds (%)",
        published: 79.0,
        aim: 79.0,
        tolerance: 3.0,
        source: "paper Table tab:main_r2r, DUET, R2R Val Seen",
    },
    Target {
        key: "frozen_seen_spl",
        what: "frozen SPL, seen-like worlds (%)",
        published: 73.0,
        aim: 73.0,
        tolerance: 3.0,
        source: "paper Table tab:main_r2r, DUET, R2R Val Seen",
    },
    Target {
        key: "frozen_unseen_sr",
        what: "frozen SR, unseen-like worlds (%)",
        published: 72.0,
        aim: 72.0,
        tolerance: 3.0,
        source: "paper Table tab:main_r2r, DUET, R2R Val Unseen",
    },
    Target {
        key: "frozen_unseen_spl",
        what: "frozen SPL, unseen-like worlds (%)",
        published: 60.0,
        aim: 60.0,
        tolerance: 3.0,
        source: "paper Table tab:main_r2r, DUET, R2R Val Unseen",
    },
    Target {
        key: "tent_seen_dsr",
        what: "Tent SR - frozen SR, seen-like (points; published 78 - 79)",
        published: -1.0,
        aim: 0.0,
        tolerance: 2.0,
        source: "paper Table tab:main_r2r, DUET + Tent, R2R Val Seen",
    },
    Target {
        key: "tent_unseen_dsr",
        what: "Tent SR - frozen SR, unseen-like (points; published 72 - 72)",
        published: 0.0,
        aim: 0.0,
        tolerance: 2.0,
        source: "paper Table tab:main_r2r, DUET + Tent, R2R Val Unseen",
    },
    Target {
        key: "cpc_absolute_hypothesis",
        what: "CPC of the absolute hypothesis (unseen)",
        published: 0.297,
        aim: 0.30,
        tolerance: 0.05,
        source: "paper Table tab:core_ablation, REVERIE Val Unseen, DUET",
    },
    Target {
        key: "cpc_grounded_evidence",
        what: "CPC of the grounded evidence (unseen)",
        published: 0.414,
        aim: 0.41,
        tolerance: 0.05,
        source: "paper Table tab:core_ablation, REVERIE Val Unseen, DUET",
    },
    Target {
        key: "wur_absolute_hypothesis",
        what: "WUR of the absolute hypothesis (unseen, %)",
        published: 31.2,
        aim: 31.2,
        tolerance: 5.0,
        source: "paper Table tab:core_ablation, REVERIE Val Unseen, DUET",
    },
    Target {
        key: "wur_grounded_evidence",
        what: "WUR of the grounded evidence (unseen, %)",
        published: 24.4,
        aim: 24.4,
        tolerance: 5.0,
        source: "paper Table tab:core_ablation, REVERIE Val Unseen, DUET",
    },
];

/// The targets of issue 11 (the ones `calibrated` was fitted to).
pub const ISSUE_11_TARGETS: usize = 8;

/// Published figures of the signals and of CGPI that are *not* fitted:
/// the simulator's values are predictions.
pub const PREDICTED: [(&str, &str, f64, &str); 8] = [
    (
        "cpc_relative_hypothesis",
        "CPC of the relative hypothesis (unseen)",
        0.463,
        "tab:core_ablation",
    ),
    (
        "wur_relative_hypothesis",
        "WUR of the relative hypothesis (unseen, %)",
        22.1,
        "tab:core_ablation",
    ),
    (
        "cpc_cgpi",
        "CPC of CGPI's signal (unseen)",
        0.572,
        "tab:core_ablation",
    ),
    (
        "wur_cgpi",
        "WUR of CGPI's signal (unseen, %)",
        15.4,
        "tab:core_ablation",
    ),
    (
        "cgpi_seen_sr",
        "CGPI SR, seen-like (%)",
        83.0,
        "tab:main_r2r (DUET + Ours)",
    ),
    (
        "cgpi_seen_spl",
        "CGPI SPL, seen-like (%)",
        77.0,
        "tab:main_r2r (DUET + Ours)",
    ),
    (
        "cgpi_unseen_sr",
        "CGPI SR, unseen-like (%)",
        79.0,
        "tab:main_r2r (DUET + Ours)",
    ),
    (
        "cgpi_unseen_spl",
        "CGPI SPL, unseen-like (%)",
        68.0,
        "tab:main_r2r (DUET + Ours)",
    ),
];

/// Where a measurement's worlds come from.
#[derive(Clone, Copy)]
pub enum Source<'a> {
    /// Generated houses ([`builtin_suite_in`]), `episodes` per seed.
    Houses { episodes: usize },
    /// Matterport3D scans with R2R episodes: a seeded sample of `limit`
    /// (`shuffle`) or the first `limit` in file order.
    R2r {
        data: &'a Mp3dData,
        limit: usize,
        shuffle: bool,
    },
}

impl Source<'_> {
    fn suite(&self, seed: u64, p: &PerceptionParams, seen: bool) -> Suite {
        match *self {
            Source::Houses { episodes } => builtin_suite_in(seed, episodes, p, seen),
            Source::R2r {
                data,
                limit,
                shuffle,
            } => data.suite(seed, limit, p, seen, shuffle),
        }
    }

    pub fn name(&self) -> String {
        match self {
            Source::Houses { episodes } => format!("generated houses, {episodes} episodes/seed"),
            Source::R2r { data, limit, .. } => {
                format!(
                    "{} ({} episodes/seed)",
                    data.file,
                    (*limit).min(data.episodes.len())
                )
            }
        }
    }
}

/// What to measure.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Scope {
    /// Frozen SR/SPL (seen and unseen).
    pub frozen: bool,
    /// Tent's SR change (seen and unseen).
    pub tent: bool,
    /// The absolute signals' CPC (unseen).
    pub absolute: bool,
    /// The predictions: the reference-relative signals and CGPI.
    pub predictions: bool,
}

impl Scope {
    pub const ALL: Scope = Scope {
        frozen: true,
        tent: true,
        absolute: true,
        predictions: true,
    };
}

/// Measured quantities, each with its per-seed values and 95% interval.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Measured {
    pub values: Vec<(String, Vec<f64>, Ci95)>,
}

impl Measured {
    fn push(&mut self, key: &str, per_seed: Vec<f64>) {
        let ci = Ci95::of(&per_seed);
        self.values.push((key.to_string(), per_seed, ci));
    }

    /// The interval of `key`, if measured.
    pub fn get(&self, key: &str) -> Option<&Ci95> {
        self.values.iter().find(|v| v.0 == key).map(|v| &v.2)
    }
}

fn method(cfg: Config, name: &str) -> MethodSpec {
    all_methods(cfg)
        .into_iter()
        .find(|m| m.name == name)
        .unwrap_or_else(|| panic!("no method {name}"))
}

/// Measures `scope` under `p` on `source` over `seeds`; [`EmptySuite`] when
/// a suite has no episode.
pub fn measure(
    source: &Source,
    p: &PerceptionParams,
    seeds: &[u64],
    scope: Scope,
) -> Result<Measured, EmptySuite> {
    let mut per: std::collections::BTreeMap<&'static str, Vec<f64>> = Default::default();
    let mut put = |k: &'static str, x: f64| per.entry(k).or_default().push(x);
    for &seed in seeds {
        let opts = RunOptions {
            seed,
            perception: *p,
            horizon: 0,
        };
        for seen in [true, false] {
            if seen && !(scope.frozen || scope.tent || scope.predictions) {
                continue;
            }
            let suite = source.suite(seed, p, seen);
            suite.check_not_empty()?;
            let nav = |spec: &MethodSpec| {
                let rec = run(&suite.worlds, &suite.stream, spec, &opts);
                score(&suite, seed, &rec)
            };
            let frozen = nav(&MethodSpec {
                name: "frozen".into(),
                method: Method::Frozen,
            })?;
            let (sr_k, spl_k, dsr_k, csr_k, cspl_k) = if seen {
                (
                    "frozen_seen_sr",
                    "frozen_seen_spl",
                    "tent_seen_dsr",
                    "cgpi_seen_sr",
                    "cgpi_seen_spl",
                )
            } else {
                (
                    "frozen_unseen_sr",
                    "frozen_unseen_spl",
                    "tent_unseen_dsr",
                    "cgpi_unseen_sr",
                    "cgpi_unseen_spl",
                )
            };
            put(sr_k, 100.0 * frozen.nav.sr);
            put(spl_k, 100.0 * frozen.nav.spl);
            if scope.tent {
                let tent = nav(&MethodSpec {
                    name: "tent".into(),
                    method: Method::Tent,
                })?;
                put(dsr_k, 100.0 * (tent.nav.sr - frozen.nav.sr));
            }
            let cfg = suite_config(&suite, Config::default(), &opts);
            let mut signal = |name: &str, cpc: &'static str, wur: Option<&'static str>| {
                let r = nav(&method(cfg, name))?;
                put(cpc, r.cpc.unwrap_or(f64::NAN));
                if let Some(w) = wur {
                    put(w, 100.0 * r.wur.unwrap_or(f64::NAN));
                }
                Ok::<_, EmptySuite>(r)
            };
            if !seen && scope.absolute {
                signal(
                    "signal-absolute-hypothesis",
                    "cpc_absolute_hypothesis",
                    Some("wur_absolute_hypothesis"),
                )?;
                signal(
                    "signal-grounded-evidence",
                    "cpc_grounded_evidence",
                    Some("wur_grounded_evidence"),
                )?;
            }
            if scope.predictions {
                if !seen {
                    signal(
                        "signal-relative-hypothesis",
                        "cpc_relative_hypothesis",
                        Some("wur_relative_hypothesis"),
                    )?;
                }
                let c = nav(&method(cfg, "cgpi"))?;
                put(csr_k, 100.0 * c.nav.sr);
                put(cspl_k, 100.0 * c.nav.spl);
                if !seen {
                    put("cpc_cgpi", c.cpc.unwrap_or(f64::NAN));
                    put("wur_cgpi", 100.0 * c.wur.unwrap_or(f64::NAN));
                }
            }
        }
    }
    let mut m = Measured::default();
    for (k, v) in per {
        m.push(k, v);
    }
    Ok(m)
}

/// Squared distance of `m` to the targets `keys`, in tolerance units
/// (missing values count as far off).
pub fn loss(m: &Measured, keys: &[&str]) -> f64 {
    keys.iter()
        .map(|k| {
            let t = TARGETS.iter().find(|t| t.key == *k);
            match (t, m.get(k).and_then(|c| c.mean)) {
                (Some(t), Some(x)) => ((x - t.aim) / t.tolerance).powi(2),
                _ => 1e6,
            }
        })
        .sum()
}

/// One evaluated point of the search.
#[derive(Clone, Debug, Serialize)]
pub struct SearchPoint {
    pub stage: &'static str,
    /// The round of the alternating evidence stages C and D (0 for A, T, B).
    pub round: usize,
    pub params: PerceptionParams,
    pub loss: f64,
}

#[allow(clippy::too_many_arguments)]
fn best_of(
    stage: &'static str,
    round: usize,
    sources: &[Source],
    seeds: &[u64],
    candidates: Vec<PerceptionParams>,
    scope: Scope,
    keys: &[&str],
    log: &mut Vec<SearchPoint>,
    progress: &dyn Fn(),
) -> Result<PerceptionParams, EmptySuite> {
    let mut best: Option<(f64, PerceptionParams)> = None;
    for p in candidates {
        let mut l = 0.0;
        for s in sources {
            l += loss(&measure(s, &p, seeds, scope)?, keys);
        }
        progress();
        log.push(SearchPoint {
            stage,
            round,
            params: p,
            loss: l,
        });
        if best.as_ref().is_none_or(|(b, _)| l < *b) {
            best = Some((l, p));
        }
    }
    // Every grid is a non-empty constant, so `best` is set; the start is
    // what an empty stage would leave.
    Ok(best.map_or(SEARCH_START, |b| b.1))
}

/// The grids of the search, in order: stage A `backbone_noise` x
/// `misread`; stage T `confidence`; stage B `shift` x `stop_bias` x
/// `unseen_misread`; then, alternating for up to [`EVIDENCE_ROUNDS`] rounds,
/// stage C `grounded_noise` and stage D `hypothesis_noise` x
/// `hypothesis_share`. The grounded-noise grid is finer between 0.2 and
/// 0.3, where the first single-pass search left the houses' CPC 0.006
/// outside its band.
pub const GRID_BACKBONE_NOISE: [f32; 6] = [0.1, 0.2, 0.3, 0.45, 0.6, 0.8];
pub const GRID_MISREAD: [f32; 5] = [0.05, 0.1, 0.15, 0.2, 0.25];
pub const GRID_CONFIDENCE: [f32; 5] = [1.5, 2.0, 3.0, 4.0, 6.0];
pub const GRID_SHIFT: [f32; 5] = [0.5, 1.0, 1.5, 2.0, 3.0];
pub const GRID_STOP_BIAS: [f32; 4] = [0.0, 0.5, 1.0, 2.0];
pub const GRID_UNSEEN_MISREAD: [f32; 4] = [0.0, 0.05, 0.1, 0.15];
pub const GRID_GROUNDED_NOISE: [f32; 11] =
    [0.1, 0.15, 0.2, 0.225, 0.25, 0.275, 0.3, 0.4, 0.5, 0.7, 1.0];
pub const GRID_HYPOTHESIS_NOISE: [f32; 5] = [0.2, 0.4, 0.7, 1.0, 1.5];
pub const GRID_HYPOTHESIS_SHARE: [f32; 5] = [0.0, 0.25, 0.5, 0.75, 1.0];

/// The grids of the oriented search ([`search_oriented`]). Its first run on
/// the calibrated set's evidence grids ended at two of their edges
/// (hypothesis noise 1.5, share 0; grounded noise 0.7, unseen level 0.6,
/// loss 4.02 with the houses' grounded CPC 0.340 and absolute-hypothesis
/// CPC 0.249 just outside their bands): these extend the hypothesis noise
/// beyond 1.5 and refine around the rest.
pub const GRID_O_GROUNDED_NOISE: [f32; 7] = [0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 1.0];
pub const GRID_O_HYPOTHESIS_NOISE: [f32; 6] = [0.7, 1.0, 1.5, 2.0, 2.5, 3.0];
pub const GRID_O_HYPOTHESIS_SHARE: [f32; 5] = [0.0, 0.25, 0.5, 0.75, 1.0];
/// Most rounds of the oriented search's alternating stages C and D.
///
/// Its second run had three stages (C grounded noise, D hypothesis noise x
/// share, E unseen level) and the calibrated search's cap of 3 rounds; its
/// third round still moved the unseen level (0.5 -> 0.55). With 8 rounds it
/// settled in round 4 where it was (loss 3.97, both absolute CPCs on the
/// houses just outside their bands): a point of coordinate descent only. A
/// probe found grounded noise 0.6 with unseen level 0.6 (loss 1.28), which
/// neither stage reaches alone, since both set the absolute signals' WUR. So
/// stage C now searches the two jointly.
pub const ORIENTED_EVIDENCE_ROUNDS: usize = 8;

/// The oriented search's `unseen_level` grid (premise 8 of `oriented`),
/// searched jointly with the grounded noise in stage C.
pub const GRID_UNSEEN_LEVEL: [f32; 9] = [0.0, 0.3, 0.5, 0.55, 0.6, 0.65, 0.7, 0.8, 1.0];

/// Most rounds of the alternating evidence stages C and D.
pub const EVIDENCE_ROUNDS: usize = 3;

/// The targets both evidence stages score: one joint loss, so that each
/// stage can only lower it (coordinate descent) and the rounds settle.
pub const EVIDENCE_KEYS: [&str; 2] = ["cpc_grounded_evidence", "cpc_absolute_hypothesis"];

/// The targets the oriented evidence stages score (one joint loss): both
/// absolute signals' CPC and WUR.
pub const ORIENTED_EVIDENCE_KEYS: [&str; 4] = [
    "cpc_grounded_evidence",
    "cpc_absolute_hypothesis",
    "wur_grounded_evidence",
    "wur_absolute_hypothesis",
];

/// Most grid points [`search`] evaluates (fewer when the evidence stages
/// settle before [`EVIDENCE_ROUNDS`]).
pub fn search_size() -> usize {
    GRID_BACKBONE_NOISE.len() * GRID_MISREAD.len()
        + GRID_CONFIDENCE.len()
        + GRID_SHIFT.len() * GRID_STOP_BIAS.len() * GRID_UNSEEN_MISREAD.len()
        + EVIDENCE_ROUNDS
            * (GRID_GROUNDED_NOISE.len()
                + GRID_HYPOTHESIS_NOISE.len() * GRID_HYPOTHESIS_SHARE.len())
}

/// Most grid points [`search_oriented`] evaluates.
pub fn oriented_search_size() -> usize {
    ORIENTED_EVIDENCE_ROUNDS
        * (GRID_O_GROUNDED_NOISE.len() * GRID_UNSEEN_LEVEL.len()
            + GRID_O_HYPOTHESIS_NOISE.len() * GRID_O_HYPOTHESIS_SHARE.len())
}

/// The search of the oriented premises (issue 19) from `start`
/// ([`PerceptionParams::oriented_start`]): the evidence stages only.
///
/// The backbone stages A, T and B are not rerun: under `oriented` the
/// frozen backbone and Tent never read the evidence and draw the same
/// random numbers as under `calibrated` (premises 0–5 unchanged), so their
/// runs, and stages A, T and B, are bit for bit those of the calibrated
/// search (a test checks the frozen runs). The evidence stages alternate,
/// up to [`ORIENTED_EVIDENCE_ROUNDS`] rounds, until a round leaves the parameters
/// where it found them: C `grounded_noise` (= `nuisance`) x `unseen_level`,
/// D `hypothesis_noise` x `hypothesis_share`, each scored by the one joint
/// loss [`ORIENTED_EVIDENCE_KEYS`].
pub fn search_oriented(
    sources: &[Source],
    seeds: &[u64],
    start: PerceptionParams,
    progress: &dyn Fn(),
) -> Result<(PerceptionParams, Vec<SearchPoint>), EmptySuite> {
    let mut log = Vec::new();
    let absolute = Scope {
        frozen: false,
        tent: false,
        absolute: true,
        predictions: false,
    };
    let keys = &ORIENTED_EVIDENCE_KEYS;
    let mut p = start;
    for round in 1..=ORIENTED_EVIDENCE_ROUNDS {
        let before = p;
        let mut grid = Vec::new();
        for &g in &GRID_O_GROUNDED_NOISE {
            for &unseen_level in &GRID_UNSEEN_LEVEL {
                grid.push(PerceptionParams {
                    unseen_level,
                    ..p.with_grounded_noise(g)
                });
            }
        }
        p = best_of(
            "C: grounded_noise (= nuisance), unseen_level -> both absolute signals' CPC and WUR",
            round,
            sources,
            seeds,
            grid,
            absolute,
            keys,
            &mut log,
            progress,
        )?;
        let mut grid = Vec::new();
        for &hypothesis_noise in &GRID_O_HYPOTHESIS_NOISE {
            for &hypothesis_share in &GRID_O_HYPOTHESIS_SHARE {
                grid.push(PerceptionParams {
                    hypothesis_noise,
                    hypothesis_share,
                    ..p
                });
            }
        }
        p = best_of(
            "D: hypothesis_noise, hypothesis_share -> both absolute signals' CPC and WUR",
            round,
            sources,
            seeds,
            grid,
            absolute,
            keys,
            &mut log,
            progress,
        )?;
        if p == before {
            break;
        }
    }
    Ok((p, log))
}

/// The staged grid search from `start` (the calibrated premises; its other
/// fields stay as they are). Deterministic: the seeds and grids fix it.
pub fn search(
    sources: &[Source],
    seeds: &[u64],
    start: PerceptionParams,
    progress: &dyn Fn(),
) -> Result<(PerceptionParams, Vec<SearchPoint>), EmptySuite> {
    let mut log = Vec::new();
    let frozen_only = Scope {
        frozen: true,
        tent: false,
        absolute: false,
        predictions: false,
    };
    let mut p = start;
    let mut grid = Vec::new();
    for &backbone_noise in &GRID_BACKBONE_NOISE {
        for &misread in &GRID_MISREAD {
            grid.push(PerceptionParams {
                backbone_noise,
                misread,
                ..p
            });
        }
    }
    p = best_of(
        "A: backbone_noise, misread -> frozen seen SR/SPL",
        0,
        sources,
        seeds,
        grid,
        frozen_only,
        &["frozen_seen_sr", "frozen_seen_spl"],
        &mut log,
        progress,
    )?;
    p = best_of(
        "T: confidence -> Tent's SR change (seen, unseen)",
        0,
        sources,
        seeds,
        GRID_CONFIDENCE
            .iter()
            .map(|&confidence| PerceptionParams { confidence, ..p })
            .collect(),
        Scope {
            frozen: true,
            tent: true,
            absolute: false,
            predictions: false,
        },
        &["tent_seen_dsr", "tent_unseen_dsr"],
        &mut log,
        progress,
    )?;
    let mut grid = Vec::new();
    for &shift in &GRID_SHIFT {
        for &stop_bias in &GRID_STOP_BIAS {
            for &unseen_misread in &GRID_UNSEEN_MISREAD {
                grid.push(PerceptionParams {
                    shift,
                    stop_bias,
                    unseen_misread,
                    unseen_noise: 0.0,
                    ..p
                });
            }
        }
    }
    p = best_of(
        "B: shift, stop_bias, unseen_misread -> frozen unseen SR/SPL",
        0,
        sources,
        seeds,
        grid,
        frozen_only,
        &["frozen_unseen_sr", "frozen_unseen_spl"],
        &mut log,
        progress,
    )?;
    p = evidence_stages(sources, seeds, p, &mut log, progress)?;
    Ok((p, log))
}

/// Stages C and D of [`search`] from `start`, alternating until a round
/// leaves the parameters unchanged (at most [`EVIDENCE_ROUNDS`] rounds).
/// Only the evidence parameters move; the frozen backbone's and Tent's
/// figures do not depend on them.
pub fn evidence_stages(
    sources: &[Source],
    seeds: &[u64],
    start: PerceptionParams,
    log: &mut Vec<SearchPoint>,
    progress: &dyn Fn(),
) -> Result<PerceptionParams, EmptySuite> {
    let absolute = Scope {
        frozen: false,
        tent: false,
        absolute: true,
        predictions: false,
    };
    let mut p = start;
    for round in 1..=EVIDENCE_ROUNDS {
        let before = p;
        p = best_of(
            "C: grounded_noise (= nuisance) -> both absolute signals' CPC",
            round,
            sources,
            seeds,
            GRID_GROUNDED_NOISE
                .iter()
                .map(|&x| p.with_grounded_noise(x))
                .collect(),
            absolute,
            &EVIDENCE_KEYS,
            log,
            progress,
        )?;
        let mut grid = Vec::new();
        for &hypothesis_noise in &GRID_HYPOTHESIS_NOISE {
            for &hypothesis_share in &GRID_HYPOTHESIS_SHARE {
                grid.push(PerceptionParams {
                    hypothesis_noise,
                    hypothesis_share,
                    ..p
                });
            }
        }
        p = best_of(
            "D: hypothesis_noise, hypothesis_share -> both absolute signals' CPC",
            round,
            sources,
            seeds,
            grid,
            absolute,
            &EVIDENCE_KEYS,
            log,
            progress,
        )?;
        if p == before {
            break;
        }
    }
    Ok(p)
}
