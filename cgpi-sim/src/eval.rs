//! Evaluation suites, the method list of the paper's tables, and the tables.
//!
//! Owns: which worlds and episodes a suite holds (generated houses, or
//! Matterport3D graphs with Room-to-Room episodes), the named methods and
//! ablations, running them over seeds on identical episode streams, and
//! rendering mean and 95% intervals. Must not touch: the metric definitions
//! (`metrics`) or the loop (`run`).

use std::collections::BTreeMap;
use std::path::Path;

use cgpi_core::{Ablation, Config, Protocol, SignalVariant};
use serde::Serialize;

use crate::agent::{PerceptionParams, SimWorld};
use crate::metrics::{episode as episode_metrics, Aggregate, CandidateGamma, Ci95, Counterfactual};
use crate::run::{run, seen_statistics, Method, MethodSpec, RunOptions, RunRecord};
use crate::world::{
    generate_episodes, generate_house, load_connectivity_dir, load_r2r, Episode, HouseParams,
    NavGraph, SplitMix64,
};

/// Worlds and an episode stream.
#[derive(Clone, Debug)]
pub struct Suite {
    pub name: String,
    pub worlds: Vec<SimWorld>,
    /// Episodes on seen (source) worlds, for the evidence statistics.
    pub seen_stream: Vec<(usize, Episode)>,
    /// The evaluation stream, on unseen worlds.
    pub stream: Vec<(usize, Episode)>,
}

fn interleave(per_world: Vec<Vec<(usize, Episode)>>, total: usize) -> Vec<(usize, Episode)> {
    let mut out = Vec::with_capacity(total);
    let mut iters: Vec<_> = per_world.into_iter().map(|v| v.into_iter()).collect();
    while out.len() < total {
        let mut any = false;
        for it in iters.iter_mut() {
            if out.len() == total {
                break;
            }
            if let Some(x) = it.next() {
                out.push(x);
                any = true;
            }
        }
        if !any {
            break;
        }
    }
    out
}

/// Seen (source) houses for the evidence statistics: world seeds disjoint from any evaluation.
fn seen_houses(
    seed: u64,
    perception: &PerceptionParams,
    first_index: usize,
) -> (Vec<SimWorld>, Vec<(usize, Episode)>) {
    let mut worlds = Vec::new();
    let mut per = Vec::new();
    for k in 0..3u64 {
        let s = seed.wrapping_mul(7919).wrapping_add(0x5EE0 + k);
        let g = generate_house(s, &HouseParams::default());
        let eps = generate_episodes(&g, s ^ 0xE9, 40);
        worlds.push(SimWorld::in_domain(g, s ^ 0xA9, true, perception, seed));
        per.push(
            eps.into_iter()
                .map(|e| (first_index + k as usize, e))
                .collect(),
        );
    }
    (worlds, interleave(per, 120))
}

/// The built-in suite: unseen generated houses for the stream, seen ones for statistics.
pub fn builtin_suite(seed: u64, episodes: usize, perception: &PerceptionParams) -> Suite {
    builtin_suite_in(seed, episodes, perception, false)
}

/// [`builtin_suite`] with the stream's six houses `seen` (seen-like:
/// no shift, no STOP bias) or unseen (shifted, as in [`builtin_suite`]).
pub fn builtin_suite_in(
    seed: u64,
    episodes: usize,
    perception: &PerceptionParams,
    seen: bool,
) -> Suite {
    let unseen = 6u64;
    let mut worlds = Vec::new();
    let mut per = Vec::new();
    for k in 0..unseen {
        let s = seed.wrapping_mul(104_729).wrapping_add(k);
        let g = generate_house(s, &HouseParams::default());
        let eps = generate_episodes(&g, s ^ 0x17, episodes.div_ceil(unseen as usize) + 1);
        worlds.push(SimWorld::in_domain(g, s ^ 0xA5, seen, perception, seed));
        per.push(eps.into_iter().map(|e| (k as usize, e)).collect());
    }
    let stream = interleave(per, episodes);
    let (seen_worlds, seen_stream) = seen_houses(seed, perception, worlds.len());
    worlds.extend(seen_worlds);
    Suite {
        name: format!(
            "generated houses (seed {seed}, {})",
            if seen { "seen-like" } else { "unseen" }
        ),
        worlds,
        seen_stream,
        stream,
    }
}

/// Matterport3D graphs and a Room-to-Room episode file, loaded once
/// ([`Mp3dData::load`]) and then decorated per seed ([`Mp3dData::suite`]).
#[derive(Clone, Debug)]
pub struct Mp3dData {
    /// The episode file's name, for suite names.
    pub file: String,
    /// The graphs of the scans the file uses (those present), by scan id.
    pub graphs: BTreeMap<String, NavGraph>,
    /// The file's episodes on those scans, in file order.
    pub episodes: Vec<Episode>,
}

impl Mp3dData {
    /// Loads the connectivity graphs of the scans `episodes_file` uses.
    pub fn load(connectivity: &Path, episodes_file: &Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(episodes_file)
            .map_err(|e| format!("{}: {e}", episodes_file.display()))?;
        let raw: Vec<serde_json::Value> =
            serde_json::from_str(&text).map_err(|e| format!("{}: {e}", episodes_file.display()))?;
        let mut scans: Vec<String> = raw
            .iter()
            .filter_map(|v| v.get("scan").and_then(|s| s.as_str()).map(String::from))
            .collect();
        scans.sort();
        scans.dedup();
        let available: Vec<String> = scans
            .into_iter()
            .filter(|s| connectivity.join(format!("{s}_connectivity.json")).exists())
            .collect();
        if available.is_empty() {
            return Err(format!(
                "no connectivity file in {} for the scans of {}",
                connectivity.display(),
                episodes_file.display()
            ));
        }
        let graphs = load_connectivity_dir(connectivity, &available).map_err(|e| e.to_string())?;
        let episodes = load_r2r(episodes_file, &graphs)
            .map_err(|e| e.to_string())?
            .episodes;
        Ok(Mp3dData {
            file: episodes_file.display().to_string(),
            graphs,
            episodes,
        })
    }

    /// The suite of `seed`: every scan decorated as a `seen` or unseen
    /// world; the stream is at most `limit` episodes, in file order or, with
    /// `shuffle`, a seeded sample without repetition; seen statistics come
    /// from generated houses.
    pub fn suite(
        &self,
        seed: u64,
        limit: usize,
        perception: &PerceptionParams,
        seen: bool,
        shuffle: bool,
    ) -> Suite {
        let index: BTreeMap<&str, usize> = self
            .graphs
            .keys()
            .enumerate()
            .map(|(i, k)| (k.as_str(), i))
            .collect();
        let mut worlds: Vec<SimWorld> = self
            .graphs
            .values()
            .enumerate()
            .map(|(i, g)| {
                SimWorld::in_domain(
                    g.clone(),
                    seed.wrapping_mul(31).wrapping_add(i as u64),
                    seen,
                    perception,
                    seed,
                )
            })
            .collect();
        let mut order: Vec<usize> = (0..self.episodes.len()).collect();
        if shuffle {
            let mut rng = SplitMix64::new(seed ^ 0x5A3B_1E00);
            for k in 0..order.len().min(limit) {
                let j = k + rng.below(order.len() - k);
                order.swap(k, j);
            }
        }
        let stream: Vec<(usize, Episode)> = order
            .into_iter()
            .take(limit)
            .filter_map(|k| {
                let e = &self.episodes[k];
                index.get(e.scan.as_str()).map(|&i| (i, e.clone()))
            })
            .collect();
        let (seen_worlds, seen_stream) = seen_houses(seed, perception, worlds.len());
        worlds.extend(seen_worlds);
        Suite {
            name: format!(
                "Matterport3D {} ({} scans, {})",
                self.file,
                index.len(),
                if seen { "seen-like" } else { "unseen" }
            ),
            worlds,
            seen_stream,
            stream,
        }
    }
}

/// Matterport3D graphs from `connectivity` with the Room-to-Room episodes of
/// `episodes_file` as the (unseen, shifted) stream, in file order, at most
/// `limit`; seen statistics come from generated houses.
pub fn mp3d_suite(
    connectivity: &Path,
    episodes_file: &Path,
    seed: u64,
    limit: usize,
    perception: &PerceptionParams,
) -> Result<Suite, String> {
    Ok(Mp3dData::load(connectivity, episodes_file)?.suite(seed, limit, perception, false, false))
}

/// Every method of the evaluation, by name: the baselines, CGPI, and the
/// ablations of the paper's Tables 5–8.
pub fn all_methods(base: Config) -> Vec<MethodSpec> {
    let cgpi = |name: &str, f: &dyn Fn(&mut Config)| {
        let mut c = base;
        f(&mut c);
        MethodSpec {
            name: name.into(),
            method: Method::Cgpi(c),
        }
    };
    vec![
        MethodSpec {
            name: "frozen".into(),
            method: Method::Frozen,
        },
        MethodSpec {
            name: "tent".into(),
            method: Method::Tent,
        },
        cgpi("cgpi-direct", &|c| c.ablation.verification = false),
        cgpi("cgpi", &|_| {}),
        cgpi("signal-absolute-hypothesis", &|c| {
            c.signal = SignalVariant::AbsoluteHypothesis
        }),
        cgpi("signal-grounded-evidence", &|c| {
            c.signal = SignalVariant::GroundedEvidence
        }),
        cgpi("signal-relative-hypothesis", &|c| {
            c.signal = SignalVariant::RelativeHypothesis
        }),
        cgpi("no-movement-credit", &|c| {
            c.ablation.movement_credit = false
        }),
        cgpi("no-stop-credit", &|c| c.ablation.stop_credit = false),
        cgpi("no-credit", &|c| {
            c.ablation = Ablation {
                movement_credit: false,
                stop_credit: false,
                ..c.ablation
            }
        }),
        cgpi("no-candidate-kl", &|c| c.ablation.candidate_kl = false),
        cgpi("episode-reset", &|c| c.protocol = Protocol::EpisodeReset),
    ]
}

/// The configuration CGPI runs with on a suite: `base` with the evidence
/// statistics measured on the suite's seen worlds.
pub fn suite_config(suite: &Suite, base: Config, opts: &RunOptions) -> Config {
    Config {
        evidence: seen_statistics(&suite.worlds, &suite.seen_stream, opts),
        ..base
    }
}

/// One method's results on one seed.
#[derive(Clone, Debug, Serialize)]
pub struct SeedResult {
    pub seed: u64,
    pub nav: Aggregate,
    pub counterfactual: Counterfactual,
    pub cpc: Option<f64>,
    pub wur: Option<f64>,
    pub pd: Option<f64>,
    pub rr: Option<f64>,
}

/// Per-episode success of a run, in stream order.
pub fn successes(suite: &Suite, rec: &RunRecord) -> Vec<f64> {
    per_episode(suite, rec)
        .iter()
        .map(|m| if m.success { 1.0 } else { 0.0 })
        .collect()
}

fn per_episode(suite: &Suite, rec: &RunRecord) -> Vec<crate::metrics::EpisodeMetrics> {
    let _ = suite;
    rec.episodes
        .iter()
        .filter_map(|e| {
            let d: Vec<f64> = e.distances.iter().map(|&x| f64::from(x)).collect();
            let l: Vec<f64> = e.edges.iter().map(|&x| f64::from(x)).collect();
            episode_metrics(&d, &l, f64::from(e.shortest)).ok()
        })
        .collect()
}

/// A run with no scorable episode: an empty suite (`--episodes 0`, a limit
/// of 0, or a file whose episodes are all unusable) has no SR or SPL.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EmptySuite {
    /// The suite's name.
    pub suite: String,
}

impl std::fmt::Display for EmptySuite {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}: no episode to score (the suite is empty; ask for at least one episode)",
            self.suite
        )
    }
}

impl std::error::Error for EmptySuite {}

impl Suite {
    /// [`EmptySuite`] when the stream has no episode.
    pub fn check_not_empty(&self) -> Result<(), EmptySuite> {
        if self.stream.is_empty() {
            Err(EmptySuite {
                suite: self.name.clone(),
            })
        } else {
            Ok(())
        }
    }
}

/// Scores one run; [`EmptySuite`] when it has no scorable episode.
pub fn score(suite: &Suite, seed: u64, rec: &RunRecord) -> Result<SeedResult, EmptySuite> {
    let eps = per_episode(suite, rec);
    let cf: Vec<CandidateGamma> = rec
        .counterfactual
        .iter()
        .map(|c| CandidateGamma {
            gamma: f64::from(c.gamma),
            retained: c.retained,
        })
        .collect();
    let nav = Aggregate::of(&eps).ok_or_else(|| EmptySuite {
        suite: suite.name.clone(),
    })?;
    Ok(SeedResult {
        seed,
        nav,
        counterfactual: Counterfactual::of(&cf),
        cpc: rec.summary.cpc,
        wur: rec.summary.wur,
        pd: rec.summary.policy_drift,
        rr: rec.summary.retention_rate,
    })
}

/// One method over seeds.
#[derive(Clone, Debug, Serialize)]
pub struct MethodRow {
    pub method: String,
    pub seeds: Vec<SeedResult>,
    pub ne: Ci95,
    pub sr: Ci95,
    pub osr: Ci95,
    pub tl: Ci95,
    pub spl: Ci95,
    pub cpc: Ci95,
    pub wur: Ci95,
    pub pd: Ci95,
    pub rr: Ci95,
    pub air: Ci95,
    pub aig: Ci95,
    pub rp: Ci95,
}

fn ci(seeds: &[SeedResult], f: impl Fn(&SeedResult) -> Option<f64>) -> Ci95 {
    Ci95::of(&seeds.iter().filter_map(f).collect::<Vec<_>>())
}

impl MethodRow {
    pub fn of(method: String, seeds: Vec<SeedResult>) -> Self {
        MethodRow {
            ne: ci(&seeds, |s| Some(s.nav.ne)),
            sr: ci(&seeds, |s| Some(s.nav.sr)),
            osr: ci(&seeds, |s| Some(s.nav.osr)),
            tl: ci(&seeds, |s| Some(s.nav.tl)),
            spl: ci(&seeds, |s| Some(s.nav.spl)),
            cpc: ci(&seeds, |s| s.cpc),
            wur: ci(&seeds, |s| s.wur),
            pd: ci(&seeds, |s| s.pd),
            rr: ci(&seeds, |s| s.rr),
            air: ci(&seeds, |s| s.counterfactual.air),
            aig: ci(&seeds, |s| s.counterfactual.aig),
            rp: ci(&seeds, |s| s.counterfactual.rp),
            method,
            seeds,
        }
    }
}

/// Runs every method on the suite of every seed (identical streams per seed).
pub fn evaluate(
    make_suite: &dyn Fn(u64) -> Result<Suite, String>,
    methods: &dyn Fn(Config) -> Vec<MethodSpec>,
    base: Config,
    seeds: &[u64],
    perception: PerceptionParams,
    horizon: u32,
    progress: &dyn Fn(),
) -> Result<(String, Vec<MethodRow>), String> {
    let mut per_method: BTreeMap<usize, (String, Vec<SeedResult>)> = BTreeMap::new();
    let mut name = String::new();
    for &seed in seeds {
        let suite = make_suite(seed)?;
        name = suite.name.clone();
        let opts = RunOptions {
            seed,
            perception,
            horizon,
        };
        let cfg = suite_config(&suite, base, &opts);
        for (i, spec) in methods(cfg).iter().enumerate() {
            let rec = run(&suite.worlds, &suite.stream, spec, &opts);
            per_method
                .entry(i)
                .or_insert_with(|| (spec.name.clone(), Vec::new()))
                .1
                .push(score(&suite, seed, &rec).map_err(|e| e.to_string())?);
            progress();
        }
    }
    Ok((
        name,
        per_method
            .into_values()
            .map(|(n, s)| MethodRow::of(n, s))
            .collect(),
    ))
}

fn cell(c: &Ci95, scale: f64, digits: usize) -> String {
    match (c.mean, c.half_width) {
        (Some(m), Some(h)) => format!("{:.*} ± {:.*}", digits, m * scale, digits, h * scale),
        (Some(m), None) => format!("{:.*}", digits, m * scale),
        _ => "n/a".into(),
    }
}

/// The paper's published CPC and WUR (a fraction) of a method's proposal
/// signal (the paper's core ablation table, `docs/METHOD.md` §12: REVERIE Val Unseen,
/// DUET), for the methods the table reports.
pub fn published_signal(method: &str) -> Option<(f64, f64)> {
    match method {
        "signal-absolute-hypothesis" => Some((0.297, 0.312)),
        "signal-grounded-evidence" => Some((0.414, 0.244)),
        "signal-relative-hypothesis" => Some((0.463, 0.221)),
        "cgpi" => Some((0.572, 0.154)),
        _ => None,
    }
}

/// The navigation table and the diagnostics table, as Markdown. The
/// diagnostics table prints the paper's CPC and WUR ([`published_signal`])
/// beside the measured ones.
pub fn render_tables(rows: &[MethodRow]) -> String {
    let mut s = String::new();
    s += "| method | SR % | SPL % | OSR % | NE m | TL m |\n|---|---|---|---|---|---|\n";
    for r in rows {
        s += &format!(
            "| {} | {} | {} | {} | {} | {} |\n",
            r.method,
            cell(&r.sr, 100.0, 1),
            cell(&r.spl, 100.0, 1),
            cell(&r.osr, 100.0, 1),
            cell(&r.ne, 1.0, 2),
            cell(&r.tl, 1.0, 2)
        );
    }
    s += "\n| method | CPC | CPC paper | WUR % | WUR % paper | PD | RR % | AIR % | AIG m | RP % |\n|---|---|---|---|---|---|---|---|---|---|\n";
    for r in rows.iter().filter(|r| r.pd.mean.is_some()) {
        let paper = published_signal(&r.method);
        s += &format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
            r.method,
            cell(&r.cpc, 1.0, 3),
            paper.map_or("—".into(), |p| format!("{:.3}", p.0)),
            cell(&r.wur, 100.0, 1),
            paper.map_or("—".into(), |p| format!("{:.1}", 100.0 * p.1)),
            cell(&r.pd, 1.0, 3),
            cell(&r.rr, 100.0, 1),
            cell(&r.air, 100.0, 1),
            cell(&r.aig, 1.0, 3),
            cell(&r.rp, 100.0, 1)
        );
    }
    s += "\n(paper: CPC and WUR published in Table tab:core_ablation, REVERIE Val Unseen, DUET)\n";
    s
}
