//! Navigation graphs ("worlds") and episodes for the seeded closed-loop
//! simulator.
//!
//! Owns: the graph an agent moves on and the episodes it is asked to solve.
//! Must not touch: perception, the adapter, the metrics (they only read a
//! graph through [`NavGraph::geodesic`], [`NavGraph::edge_length`] and
//! [`NavGraph::neighbors`]).
//!
//! # Worlds
//!
//! A [`NavGraph`] is a set of nodes with 3-D positions (metres, z up, the
//! camera position as in Matterport3D) joined by undirected navigable edges.
//! An edge's length is the Euclidean distance between its end points (the
//! Matterport3D Simulator's convention) and the geodesic distance between
//! two nodes is the shortest path over edge lengths. All-pairs geodesics and
//! shortest-path trees are computed once, when the graph is built
//! ([`NavGraph::new`]), by Dijkstra from every node in `f64`.
//!
//! Two sources:
//!
//! * [`generate_house`] (the default, needs no files): house-like graphs with
//!   rooms on both sides of a corridor, doors, and floors joined by
//!   switch-back stairs, tuned to the node spacing and degree of the real
//!   Matterport3D graphs (about 2 m between neighbours, about 4 neighbours).
//! * [`load_connectivity`] / [`load_connectivity_dir`]: the official
//!   Matterport3D Simulator `<scan>_connectivity.json` files, and
//!   [`load_r2r`] for Room-to-Room episode files on those scans.
//!
//! # Episodes
//!
//! An [`Episode`] is a start node, a goal node, the reference path between
//! them, the agent's initial heading and a step cap ([`STEP_CAP`] = 15 as in
//! the R2R agents). [`generate_episodes`] samples episodes with R2R's
//! statistics ([`EpisodeParams`]).
//!
//! # Determinism
//!
//! Everything random is drawn from [`SplitMix64`], seeded by the caller, and
//! uses only `+ - * /` and `sqrt` on `f64` (all exactly rounded under IEEE
//! 754), plus `libm` for `atan2`; no hash-map iteration order reaches a
//! result. The same seed gives the same graph and episodes on every
//! platform.
//!
//! # Headings
//!
//! Headings follow the Matterport3D Simulator (and so the R2R `heading`
//! field): radians in `[0, 2π)`, measured in the xy plane from the +y axis,
//! clockwise (towards +x), i.e. `atan2(dx, dy)`.

use std::cmp::Reverse;
use std::collections::{BTreeMap, BTreeSet, BinaryHeap};
use std::fmt;
use std::path::{Path, PathBuf};

use serde::Deserialize;

/// Step cap of an episode (as in the R2R agents).
pub const STEP_CAP: u32 = 15;

/// "No predecessor" in the shortest-path trees.
const NONE: u32 = u32::MAX;

// ---------------------------------------------------------------------------
// PRNG
// ---------------------------------------------------------------------------

/// The core's SplitMix64 (Steele, Lea and Flood, 2014) with the draws the
/// world generator needs. Every value depends only on the seed and the
/// number of draws.
#[derive(Clone, Debug)]
pub struct SplitMix64(cgpi_core::rng::SplitMix64);

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        SplitMix64(cgpi_core::rng::SplitMix64::new(seed))
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0.next_u64()
    }

    /// Uniform in `[0, 1)` with 53 random bits.
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in `[lo, hi)`.
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// Uniform in `0..n` (`n > 0`), by Lemire's multiply-shift (bias < n / 2^64).
    pub fn below(&mut self, n: usize) -> usize {
        assert!(n > 0, "SplitMix64::below(0)");
        ((u128::from(self.next_u64()) * n as u128) >> 64) as usize
    }

    /// True with probability `p`.
    pub fn chance(&mut self, p: f64) -> bool {
        self.unit() < p
    }
}

// ---------------------------------------------------------------------------
// Navigation graphs
// ---------------------------------------------------------------------------

/// A navigation graph. Built by [`NavGraph::new`], which also computes the
/// all-pairs geodesics; treat the public fields as read-only (changing them
/// does not update the geodesics — build a new graph instead).
#[derive(Clone, Debug)]
pub struct NavGraph {
    /// Scan id (loaded graphs) or `house-<seed>` (generated ones).
    pub name: String,
    /// Node ids (viewpoint ids for Matterport3D graphs), unique.
    pub ids: Vec<String>,
    /// Node positions, metres, z up.
    pub positions: Vec<[f32; 3]>,
    /// Neighbours of each node, sorted ascending, no self-loops, no duplicates.
    pub neighbors: Vec<Vec<usize>>,
    index: BTreeMap<String, usize>,
    /// `dist[s * n + v]`: geodesic from `s` to `v`, `f32::INFINITY` if unreachable.
    dist: Vec<f32>,
    /// `pred[s * n + v]`: predecessor of `v` on the shortest path from `s`.
    pred: Vec<u32>,
}

/// Summary statistics of a graph ([`NavGraph::stats`]).
#[derive(Clone, Debug, PartialEq)]
pub struct GraphStats {
    pub nodes: usize,
    /// Undirected edges.
    pub edges: usize,
    /// `2 * edges / nodes`.
    pub mean_degree: f32,
    /// Mean edge length, metres (0 without edges).
    pub mean_edge_length: f32,
    pub min_edge_length: f32,
    pub max_edge_length: f32,
    /// Estimated number of floors ([`count_floors`]).
    pub floors: usize,
    /// Connected components (1 = connected).
    pub components: usize,
    /// Nodes without neighbours.
    pub isolated: usize,
}

fn dist64(a: [f32; 3], b: [f32; 3]) -> f64 {
    let dx = f64::from(a[0]) - f64::from(b[0]);
    let dy = f64::from(a[1]) - f64::from(b[1]);
    let dz = f64::from(a[2]) - f64::from(b[2]);
    (dx * dx + dy * dy + dz * dz).sqrt()
}

impl NavGraph {
    /// Builds a graph from node ids, positions and undirected edges (pairs of
    /// node indices, in either order; duplicates and self-loops are dropped)
    /// and computes all-pairs geodesics (O(n · E log n)).
    ///
    /// # Panics
    /// If `ids` and `positions` differ in length, an id repeats, or an edge
    /// names a node out of range.
    pub fn new(
        name: impl Into<String>,
        ids: Vec<String>,
        positions: Vec<[f32; 3]>,
        edges: &[(usize, usize)],
    ) -> NavGraph {
        let n = ids.len();
        assert_eq!(
            n,
            positions.len(),
            "NavGraph::new: {} ids but {} positions",
            n,
            positions.len()
        );
        assert!(n < NONE as usize, "NavGraph::new: too many nodes");
        let mut index = BTreeMap::new();
        for (i, id) in ids.iter().enumerate() {
            assert!(
                index.insert(id.clone(), i).is_none(),
                "NavGraph::new: duplicate node id {id:?}"
            );
        }
        let mut neighbors = vec![Vec::new(); n];
        for &(a, b) in edges {
            assert!(
                a < n && b < n,
                "NavGraph::new: edge ({a}, {b}) out of range (n = {n})"
            );
            if a != b {
                neighbors[a].push(b);
                neighbors[b].push(a);
            }
        }
        for nb in &mut neighbors {
            nb.sort_unstable();
            nb.dedup();
        }
        let mut g = NavGraph {
            name: name.into(),
            ids,
            positions,
            neighbors,
            index,
            dist: Vec::new(),
            pred: Vec::new(),
        };
        g.compute_geodesics();
        g
    }

    fn compute_geodesics(&mut self) {
        let n = self.len();
        self.dist = vec![f32::INFINITY; n * n];
        self.pred = vec![NONE; n * n];
        // Edge lengths once, aligned with `neighbors`.
        let lengths: Vec<Vec<f64>> = (0..n)
            .map(|u| {
                self.neighbors[u]
                    .iter()
                    .map(|&v| dist64(self.positions[u], self.positions[v]))
                    .collect()
            })
            .collect();
        let mut d = vec![f64::INFINITY; n];
        let mut done = vec![false; n];
        let mut heap = BinaryHeap::new();
        for s in 0..n {
            d.iter_mut().for_each(|x| *x = f64::INFINITY);
            done.iter_mut().for_each(|x| *x = false);
            let pred = &mut self.pred[s * n..(s + 1) * n];
            d[s] = 0.0;
            // Non-negative f64s order like their bit patterns; ties go to the
            // lower node index, so the trees are deterministic.
            heap.push(Reverse((0u64, s)));
            while let Some(Reverse((_, u))) = heap.pop() {
                if done[u] {
                    continue;
                }
                done[u] = true;
                for (&v, &len) in self.neighbors[u].iter().zip(&lengths[u]) {
                    let nd = d[u] + len;
                    if nd < d[v] {
                        d[v] = nd;
                        pred[v] = u as u32;
                        heap.push(Reverse((nd.to_bits(), v)));
                    }
                }
            }
            for (out, &x) in self.dist[s * n..(s + 1) * n].iter_mut().zip(&d) {
                *out = x as f32;
            }
        }
    }

    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.ids.len()
    }

    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }

    /// Geodesic (shortest-path) distance from `u` to `v`, metres;
    /// `f32::INFINITY` if `v` cannot be reached from `u`.
    pub fn geodesic(&self, u: usize, v: usize) -> f32 {
        let n = self.len();
        assert!(
            u < n && v < n,
            "NavGraph::geodesic({u}, {v}) out of range (n = {n})"
        );
        self.dist[u * n + v]
    }

    /// Euclidean distance between `u` and `v`, metres: the length of the edge
    /// `u`–`v` when they are neighbours.
    pub fn edge_length(&self, u: usize, v: usize) -> f32 {
        dist64(self.positions[u], self.positions[v]) as f32
    }

    /// Whether `u`–`v` is an edge.
    pub fn has_edge(&self, u: usize, v: usize) -> bool {
        self.neighbors[u].binary_search(&v).is_ok()
    }

    /// The shortest path from `u` to `v`, both included (`[u]` when
    /// `u == v`); `None` if `v` cannot be reached. Deterministic: among
    /// equally short paths the same one is always returned.
    pub fn shortest_path(&self, u: usize, v: usize) -> Option<Vec<usize>> {
        let hops = self.hops(u, v)?;
        let n = self.len();
        let mut path = vec![v; hops + 1];
        let mut x = v;
        for slot in path.iter_mut().rev().skip(1) {
            x = self.pred[u * n + x] as usize;
            *slot = x;
        }
        debug_assert_eq!(path[0], u);
        Some(path)
    }

    /// Number of edges of [`shortest_path`](Self::shortest_path)`(u, v)`.
    pub fn hops(&self, u: usize, v: usize) -> Option<usize> {
        let n = self.len();
        assert!(
            u < n && v < n,
            "NavGraph::hops({u}, {v}) out of range (n = {n})"
        );
        if self.dist[u * n + v].is_infinite() {
            return None;
        }
        let mut hops = 0;
        let mut x = v;
        while x != u {
            x = self.pred[u * n + x] as usize;
            hops += 1;
        }
        Some(hops)
    }

    /// Length of a path (sum of its edge lengths, `f64` then rounded), metres.
    pub fn path_length(&self, path: &[usize]) -> f32 {
        path.windows(2)
            .map(|w| dist64(self.positions[w[0]], self.positions[w[1]]))
            .sum::<f64>() as f32
    }

    /// Heading from `u` towards `v`, Matterport3D convention: radians in
    /// `[0, 2π)` from +y, clockwise (towards +x), i.e. `atan2(dx, dy)`.
    /// 0 when the two are at the same xy position.
    pub fn heading(&self, u: usize, v: usize) -> f32 {
        let dx = f64::from(self.positions[v][0]) - f64::from(self.positions[u][0]);
        let dy = f64::from(self.positions[v][1]) - f64::from(self.positions[u][1]);
        if dx == 0.0 && dy == 0.0 {
            return 0.0;
        }
        let mut h = libm::atan2(dx, dy);
        if h < 0.0 {
            h += std::f64::consts::TAU;
        }
        let h = h as f32;
        // Rounding to f32 may land exactly on 2π.
        if h >= std::f32::consts::TAU {
            0.0
        } else {
            h
        }
    }

    /// Index of the node with id `id`.
    pub fn index_of(&self, id: &str) -> Option<usize> {
        self.index.get(id).copied()
    }

    /// Summary statistics.
    pub fn stats(&self) -> GraphStats {
        let n = self.len();
        let mut edges = 0usize;
        let mut total = 0f64;
        let mut min = f64::INFINITY;
        let mut max = 0f64;
        for u in 0..n {
            for &v in self.neighbors[u].iter().filter(|&&v| v > u) {
                let l = dist64(self.positions[u], self.positions[v]);
                edges += 1;
                total += l;
                min = min.min(l);
                max = max.max(l);
            }
        }
        // Components: a node's component is represented by its lowest
        // reachable index.
        let components = (0..n)
            .filter(|&u| (0..u).all(|w| self.dist[u * n + w].is_infinite()))
            .count();
        GraphStats {
            nodes: n,
            edges,
            mean_degree: if n == 0 {
                0.0
            } else {
                (2 * edges) as f32 / n as f32
            },
            mean_edge_length: if edges == 0 {
                0.0
            } else {
                (total / edges as f64) as f32
            },
            min_edge_length: if edges == 0 { 0.0 } else { min as f32 },
            max_edge_length: max as f32,
            floors: count_floors(&self.positions),
            components,
            isolated: self.neighbors.iter().filter(|nb| nb.is_empty()).count(),
        }
    }
}

/// Estimated number of floors from node heights. The sorted z values are
/// split into clusters wherever two consecutive values differ by more than
/// 0.5 m; clusters of fewer than `max(3, n / 20)` nodes (stairs, odd
/// viewpoints) are dropped; the remaining clusters are storeys unless one
/// starts less than 1.5 m above the previous one, in which case they are
/// split levels of one floor. A heuristic (on the 61 R2R training scans it
/// gives 1–4 floors).
pub fn count_floors(positions: &[[f32; 3]]) -> usize {
    if positions.is_empty() {
        return 0;
    }
    let mut z: Vec<f32> = positions.iter().map(|p| p[2]).collect();
    z.sort_by(f32::total_cmp);
    let min_size = (positions.len() / 20).max(3);
    let mut floors = 0;
    let mut top = f32::NEG_INFINITY;
    let mut start = 0;
    for end in 1..=z.len() {
        if end == z.len() || z[end] - z[end - 1] > 0.5 {
            if end - start >= min_size {
                if z[start] - top >= 1.5 {
                    floors += 1;
                }
                top = z[end - 1];
            }
            start = end;
        }
    }
    floors.max(1)
}

// ---------------------------------------------------------------------------
// Errors
// ---------------------------------------------------------------------------

/// Why a world or episode file could not be loaded. `Display` names the file
/// and what is wrong with it.
#[derive(Debug)]
pub enum WorldError {
    /// The file (or directory) could not be read.
    Io { path: PathBuf, err: std::io::Error },
    /// The file is not JSON of the expected shape (serde's message, with line
    /// and column).
    Json { path: PathBuf, msg: String },
    /// The file parses but its content is inconsistent.
    Format { path: PathBuf, msg: String },
}

impl WorldError {
    /// The file the error is about.
    pub fn path(&self) -> &Path {
        match self {
            WorldError::Io { path, .. }
            | WorldError::Json { path, .. }
            | WorldError::Format { path, .. } => path,
        }
    }

    fn format(path: &Path, msg: impl Into<String>) -> WorldError {
        WorldError::Format {
            path: path.to_path_buf(),
            msg: msg.into(),
        }
    }
}

impl fmt::Display for WorldError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            WorldError::Io { path, err } => write!(f, "{}: cannot read: {err}", path.display()),
            WorldError::Json { path, msg } => write!(
                f,
                "{}: not a valid file of this kind: {msg}",
                path.display()
            ),
            WorldError::Format { path, msg } => write!(f, "{}: {msg}", path.display()),
        }
    }
}

impl std::error::Error for WorldError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            WorldError::Io { err, .. } => Some(err),
            _ => None,
        }
    }
}

fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T, WorldError> {
    let bytes = std::fs::read(path).map_err(|err| WorldError::Io {
        path: path.to_path_buf(),
        err,
    })?;
    serde_json::from_slice(&bytes).map_err(|e| WorldError::Json {
        path: path.to_path_buf(),
        msg: e.to_string(),
    })
}

// ---------------------------------------------------------------------------
// Matterport3D connectivity graphs
// ---------------------------------------------------------------------------

#[derive(Deserialize)]
struct RawViewpoint {
    image_id: String,
    pose: Vec<f64>,
    included: bool,
    unobstructed: Vec<bool>,
    // `visible` and `height` are not needed.
}

/// Loads one Matterport3D Simulator `<scan>_connectivity.json` file: a JSON
/// array of viewpoints with `image_id`, `pose` (16 floats, row-major 4x4;
/// the position is `pose[3], pose[7], pose[11]`), `included` and
/// `unobstructed` (one flag per viewpoint of the file). Excluded viewpoints
/// are dropped, with their edges; an edge is present if either of its end
/// points marks the other unobstructed. Nodes keep the file's order. The
/// graph's name is the file name without `_connectivity.json` (or `.json`).
/// Other fields (`visible`, `height`) are ignored.
pub fn load_connectivity(path: &Path) -> Result<NavGraph, WorldError> {
    let raw: Vec<RawViewpoint> = read_json(path)?;
    let n = raw.len();
    if n == 0 {
        return Err(WorldError::format(path, "contains no viewpoints"));
    }
    let mut seen = BTreeSet::new();
    let mut node_of = vec![None; n];
    let mut ids = Vec::new();
    let mut positions = Vec::new();
    for (i, vp) in raw.iter().enumerate() {
        let what = || format!("viewpoint {i} ({:?})", vp.image_id);
        if !seen.insert(vp.image_id.as_str()) {
            return Err(WorldError::format(
                path,
                format!("{}: duplicate image_id", what()),
            ));
        }
        if vp.pose.len() != 16 {
            return Err(WorldError::format(
                path,
                format!("{}: pose has {} values, expected 16", what(), vp.pose.len()),
            ));
        }
        if vp.unobstructed.len() != n {
            return Err(WorldError::format(
                path,
                format!(
                    "{}: unobstructed has {} flags, expected {n} (one per viewpoint in the file)",
                    what(),
                    vp.unobstructed.len()
                ),
            ));
        }
        if !vp.included {
            continue;
        }
        let p = [vp.pose[3], vp.pose[7], vp.pose[11]];
        if p.iter().any(|x| !x.is_finite() || x.abs() > 1e6) {
            return Err(WorldError::format(
                path,
                format!("{}: position {p:?} is not finite", what()),
            ));
        }
        node_of[i] = Some(ids.len());
        ids.push(vp.image_id.clone());
        positions.push([p[0] as f32, p[1] as f32, p[2] as f32]);
    }
    if ids.is_empty() {
        return Err(WorldError::format(path, "no included viewpoints"));
    }
    let mut edges = BTreeSet::new();
    for (i, vp) in raw.iter().enumerate() {
        let Some(a) = node_of[i] else { continue };
        for (j, _) in vp.unobstructed.iter().enumerate().filter(|(_, &u)| u) {
            if let Some(b) = node_of[j] {
                if a != b {
                    edges.insert((a.min(b), a.max(b)));
                }
            }
        }
    }
    let edges: Vec<(usize, usize)> = edges.into_iter().collect();
    Ok(NavGraph::new(scan_name(path), ids, positions, &edges))
}

fn scan_name(path: &Path) -> String {
    let file = path
        .file_name()
        .map(|f| f.to_string_lossy().into_owned())
        .unwrap_or_default();
    file.strip_suffix("_connectivity.json")
        .or_else(|| file.strip_suffix(".json"))
        .unwrap_or(&file)
        .to_string()
}

/// Loads `<dir>/<scan>_connectivity.json` for each of `scans`, or, when
/// `scans` is empty, every `*_connectivity.json` file in `dir` (in file-name
/// order). Keyed by scan id.
pub fn load_connectivity_dir(
    dir: &Path,
    scans: &[String],
) -> Result<BTreeMap<String, NavGraph>, WorldError> {
    let io = |err| WorldError::Io {
        path: dir.to_path_buf(),
        err,
    };
    let names: Vec<String> = if scans.is_empty() {
        let mut names = Vec::new();
        for entry in std::fs::read_dir(dir).map_err(io)? {
            let file = entry
                .map_err(io)?
                .file_name()
                .to_string_lossy()
                .into_owned();
            if let Some(scan) = file.strip_suffix("_connectivity.json") {
                names.push(scan.to_string());
            }
        }
        names.sort();
        names
    } else {
        scans.to_vec()
    };
    let mut graphs = BTreeMap::new();
    for scan in names {
        let g = load_connectivity(&dir.join(format!("{scan}_connectivity.json")))?;
        graphs.insert(scan, g);
    }
    Ok(graphs)
}

// ---------------------------------------------------------------------------
// Episodes
// ---------------------------------------------------------------------------

/// One navigation episode on a graph.
#[derive(Clone, Debug, PartialEq)]
pub struct Episode {
    /// R2R `path_id`, or `<graph>/<seed>/<k>` for generated episodes.
    pub id: String,
    /// The graph's name (scan id).
    pub scan: String,
    pub start: usize,
    pub goal: usize,
    /// Node indices from `start` to `goal`, consecutive nodes adjacent.
    pub reference_path: Vec<usize>,
    /// Initial heading, radians, Matterport3D convention ([`NavGraph::heading`]).
    pub heading: f32,
    /// Maximum number of actions.
    pub step_cap: u32,
    /// Instructions (R2R: usually three); empty for generated episodes.
    pub instructions: Vec<String>,
}

/// Episodes of an R2R file ([`load_r2r`]).
#[derive(Clone, Debug, PartialEq)]
pub struct R2rEpisodes {
    pub episodes: Vec<Episode>,
    /// Episodes skipped because their scan was not among the loaded graphs.
    pub skipped: usize,
    /// Those scans.
    pub missing_scans: BTreeSet<String>,
}

#[derive(Deserialize)]
struct RawEpisode {
    scan: String,
    path_id: serde_json::Value,
    path: Vec<String>,
    heading: f64,
    #[serde(default)]
    instructions: Vec<String>,
    // `distance` is recomputed from the graph.
}

/// Loads a Room-to-Room episode file (JSON array of objects with `scan`,
/// `path_id`, `path` (viewpoint ids, start first, goal last), `heading`,
/// `instructions`; `distance` is ignored, use [`NavGraph::path_length`] or
/// [`NavGraph::geodesic`]). Episodes whose scan is not in `graphs` are
/// skipped and counted. A path must be non-empty, name viewpoints of its
/// scan's graph, and step along edges; otherwise the file is rejected.
pub fn load_r2r(
    path: &Path,
    graphs: &BTreeMap<String, NavGraph>,
) -> Result<R2rEpisodes, WorldError> {
    let raw: Vec<RawEpisode> = read_json(path)?;
    let mut out = R2rEpisodes {
        episodes: Vec::new(),
        skipped: 0,
        missing_scans: BTreeSet::new(),
    };
    for (k, ep) in raw.into_iter().enumerate() {
        let id = match &ep.path_id {
            serde_json::Value::String(s) => s.clone(),
            serde_json::Value::Number(x) => x.to_string(),
            other => {
                return Err(WorldError::format(
                    path,
                    format!("episode {k}: path_id {other} is not a number or string"),
                ))
            }
        };
        let what = format!("episode {k} (path_id {id}, scan {})", ep.scan);
        let Some(g) = graphs.get(&ep.scan) else {
            out.skipped += 1;
            out.missing_scans.insert(ep.scan);
            continue;
        };
        if ep.path.is_empty() {
            return Err(WorldError::format(path, format!("{what}: empty path")));
        }
        let mut nodes = Vec::with_capacity(ep.path.len());
        for vp in &ep.path {
            match g.index_of(vp) {
                Some(i) => nodes.push(i),
                None => {
                    return Err(WorldError::format(
                        path,
                        format!("{what}: viewpoint {vp} is not an included viewpoint of the scan"),
                    ))
                }
            }
        }
        if let Some(w) = nodes.windows(2).find(|w| !g.has_edge(w[0], w[1])) {
            return Err(WorldError::format(
                path,
                format!(
                    "{what}: {} -> {} is not a navigable edge",
                    g.ids[w[0]], g.ids[w[1]]
                ),
            ));
        }
        if !ep.heading.is_finite() {
            return Err(WorldError::format(
                path,
                format!("{what}: heading is not finite"),
            ));
        }
        out.episodes.push(Episode {
            id,
            scan: ep.scan,
            start: nodes[0],
            goal: *nodes.last().expect("non-empty"),
            reference_path: nodes,
            heading: ep.heading as f32,
            step_cap: STEP_CAP,
            instructions: ep.instructions,
        });
    }
    Ok(out)
}

/// What generated episodes look like. The defaults are the R2R statistics
/// the project was asked for: shortest paths of 4–7 edges and 5–20 m. (The
/// R2R train and val_seen files have 3–6 edges, almost all 4–6.)
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeParams {
    pub min_edges: usize,
    pub max_edges: usize,
    /// Metres, inclusive.
    pub min_distance: f32,
    pub max_distance: f32,
    pub step_cap: u32,
}

impl Default for EpisodeParams {
    fn default() -> Self {
        EpisodeParams {
            min_edges: 4,
            max_edges: 7,
            min_distance: 5.0,
            max_distance: 20.0,
            step_cap: STEP_CAP,
        }
    }
}

/// [`generate_episodes_with`] with the default (R2R-like) [`EpisodeParams`].
pub fn generate_episodes(graph: &NavGraph, seed: u64, count: usize) -> Vec<Episode> {
    generate_episodes_with(graph, seed, count, &EpisodeParams::default())
}

/// `count` episodes on `graph`: (start, goal) pairs drawn uniformly, without
/// repetition while possible, from all pairs whose shortest path has
/// `min_edges..=max_edges` edges and `min_distance..=max_distance` metres;
/// the reference path is that shortest path, the initial heading is uniform
/// in `[0, 2π)`. Returns fewer (none) if the graph has no such pair.
pub fn generate_episodes_with(
    graph: &NavGraph,
    seed: u64,
    count: usize,
    params: &EpisodeParams,
) -> Vec<Episode> {
    let n = graph.len();
    let mut pairs = Vec::new();
    let mut hops = vec![usize::MAX; n];
    for s in 0..n {
        // Hop counts along the shortest-path tree of `s`, memoised.
        hops.iter_mut().for_each(|h| *h = usize::MAX);
        hops[s] = 0;
        for v in 0..n {
            let d = graph.dist[s * n + v];
            if d.is_infinite() || d < params.min_distance || d > params.max_distance {
                continue;
            }
            let mut chain = Vec::new();
            let mut x = v;
            while hops[x] == usize::MAX {
                chain.push(x);
                x = graph.pred[s * n + x] as usize;
            }
            let mut h = hops[x];
            for &y in chain.iter().rev() {
                h += 1;
                hops[y] = h;
            }
            if (params.min_edges..=params.max_edges).contains(&hops[v]) {
                pairs.push((s, v));
            }
        }
    }
    let mut rng = SplitMix64::new(seed ^ 0x5EED_E915_0DE5_0000);
    let mut out = Vec::with_capacity(count);
    if pairs.is_empty() {
        return out;
    }
    let mut next = pairs.len();
    for k in 0..count {
        if next == pairs.len() {
            next = 0;
        }
        // Partial Fisher–Yates: draw pairs[next] from the not yet drawn ones.
        let j = next + rng.below(pairs.len() - next);
        pairs.swap(next, j);
        let (s, g) = pairs[next];
        next += 1;
        let mut heading = rng.uniform(0.0, std::f64::consts::TAU) as f32;
        if heading >= std::f32::consts::TAU {
            heading = 0.0;
        }
        out.push(Episode {
            id: format!("{}/{seed}/{k}", graph.name),
            scan: graph.name.clone(),
            start: s,
            goal: g,
            reference_path: graph.shortest_path(s, g).expect("reachable"),
            heading,
            step_cap: params.step_cap,
            instructions: Vec::new(),
        });
    }
    out
}

// ---------------------------------------------------------------------------
// House generator
// ---------------------------------------------------------------------------

/// Parameters of [`generate_house`]. The defaults give graphs shaped like
/// the Matterport3D ones (about 120 nodes over two floors, about 2 m between
/// neighbours, mean degree about 4). Out-of-range values are clamped to
/// sane minimums.
#[derive(Clone, Debug, PartialEq)]
pub struct HouseParams {
    /// Floors, joined by one staircase per pair of consecutive floors (≥ 1).
    pub floors: u32,
    /// Rooms per floor, split between the two sides of the corridor (≥ 1).
    pub rooms_per_floor: u32,
    /// Target distance between neighbouring nodes, metres.
    pub spacing: f32,
    /// Room extent along the corridor, metres (`[min, max]`).
    pub room_width: [f32; 2],
    /// Room extent away from the corridor, metres (`[min, max]`).
    pub room_depth: [f32; 2],
    /// Corridor width, metres (its nodes run along its centre line).
    pub corridor_width: f32,
    /// Storey height, metres (each storey drawn in `[h - 0.2, h + 0.3]`).
    pub floor_height: f32,
    /// Camera (node) height above the floor, metres.
    pub camera_height: f32,
    /// Nodes on each flight of stairs (between the two floors' corridors).
    pub stair_nodes: u32,
    /// Probability of each diagonal edge of a room's node grid.
    pub diagonal_prob: f32,
    /// Probability of an edge skipping one node (4 m) along a room row or
    /// column, or along the corridor.
    pub skip_prob: f32,
    /// Probability of a door between two rooms side by side.
    pub connecting_door_prob: f32,
}

impl Default for HouseParams {
    fn default() -> Self {
        HouseParams {
            floors: 2,
            rooms_per_floor: 8,
            spacing: 2.0,
            room_width: [3.0, 7.0],
            room_depth: [3.0, 6.0],
            corridor_width: 1.6,
            floor_height: 3.2,
            camera_height: 1.5,
            stair_nodes: 3,
            diagonal_prob: 0.8,
            skip_prob: 0.3,
            connecting_door_prob: 0.4,
        }
    }
}

struct Builder {
    ids: Vec<String>,
    pos: Vec<[f64; 3]>,
    edges: Vec<(usize, usize)>,
}

impl Builder {
    fn node(&mut self, id: String, p: [f64; 3]) -> usize {
        self.ids.push(id);
        self.pos.push(p);
        self.pos.len() - 1
    }
    fn edge(&mut self, a: usize, b: usize) {
        self.edges.push((a, b));
    }
}

/// A house-like navigation graph, fully determined by `seed` and `params`,
/// always connected. Each floor has a corridor along +x (nodes on its centre
/// line) with rooms on both sides; a room is a jittered grid of nodes about
/// `spacing` apart (grid edges, some diagonals, a few 2-cell edges), with a
/// door to the corridor (one or two corridor nodes) and sometimes a door to
/// the next room. Consecutive floors are joined by a switch-back staircase
/// west of the corridors (`stair_nodes` nodes rising from the first corridor
/// node of the lower floor to that of the upper floor). Node z is the
/// camera height above the storey's floor. Ids: `f<floor>-c<k>` (corridor),
/// `f<floor>-r<room>-<col>-<row>` (rooms), `s<floor>-<k>` (stairs).
pub fn generate_house(seed: u64, params: &HouseParams) -> NavGraph {
    let floors = params.floors.max(1) as usize;
    let rooms = params.rooms_per_floor.max(1) as usize;
    let s = f64::from(params.spacing).max(0.5);
    let fix = |r: [f32; 2]| {
        let lo = f64::from(r[0]).max(0.5);
        (lo, f64::from(r[1]).max(lo))
    };
    let (w_lo, w_hi) = fix(params.room_width);
    let (d_lo, d_hi) = fix(params.room_depth);
    let cw = f64::from(params.corridor_width).max(0.5);
    let fh = f64::from(params.floor_height).max(1.0);
    let cam = f64::from(params.camera_height).max(0.0);
    let p_diag = f64::from(params.diagonal_prob);
    let p_skip = f64::from(params.skip_prob);
    let p_conn = f64::from(params.connecting_door_prob);
    let jitter = 0.12 * s;

    let mut rng = SplitMix64::new(seed);
    let mut b = Builder {
        ids: Vec::new(),
        pos: Vec::new(),
        edges: Vec::new(),
    };
    let mut corridor_start = Vec::with_capacity(floors);
    let mut z_floor = 0.0;
    for f in 0..floors {
        if f > 0 {
            z_floor += rng.uniform(fh - 0.2, fh + 0.3);
        }
        let z = z_floor + cam;
        let zj = |rng: &mut SplitMix64| z + rng.uniform(-0.05, 0.05);
        // Rooms: sizes first, then the corridor they line.
        let top = rooms.div_ceil(2);
        let sizes: Vec<(f64, f64)> = (0..rooms)
            .map(|_| (rng.uniform(w_lo, w_hi), rng.uniform(d_lo, d_hi)))
            .collect();
        let side_len = |r: &[(f64, f64)]| r.iter().map(|x| x.0).sum::<f64>();
        let length = side_len(&sizes[..top])
            .max(side_len(&sizes[top..]))
            .max(2.0 * s);
        let nc = ((length / s).round() as usize).max(2);
        let step = length / nc as f64;
        let corridor: Vec<usize> = (0..nc)
            .map(|k| {
                let p = [
                    (k as f64 + 0.5) * step + rng.uniform(-jitter, jitter),
                    0.5 * cw + rng.uniform(-0.15, 0.15),
                    zj(&mut rng),
                ];
                b.node(format!("f{f}-c{k}"), p)
            })
            .collect();
        for k in 1..nc {
            b.edge(corridor[k - 1], corridor[k]);
            if k >= 2 && rng.chance(p_skip) {
                b.edge(corridor[k - 2], corridor[k]);
            }
        }
        corridor_start.push(corridor[0]);
        for (side_rooms, first, up) in [(&sizes[..top], 0, true), (&sizes[top..], top, false)] {
            let mut x0 = 0.0;
            // (grid, rows) of the previous room on this side, for connecting doors.
            let mut prev: Option<(Vec<Vec<usize>>, usize)> = None;
            for (r, &(w, d)) in side_rooms.iter().enumerate() {
                let room = first + r;
                let nx = ((w / s).round() as usize).max(1);
                let ny = ((d / s).round() as usize).max(1);
                let (dx, dy) = (w / nx as f64, d / ny as f64);
                // grid[i][j]: column i along x, row j away from the corridor.
                let grid: Vec<Vec<usize>> = (0..nx)
                    .map(|i| {
                        (0..ny)
                            .map(|j| {
                                let off = (j as f64 + 0.5) * dy + rng.uniform(-jitter, jitter);
                                let y = if up { cw + off } else { -off };
                                let x = x0 + (i as f64 + 0.5) * dx + rng.uniform(-jitter, jitter);
                                b.node(format!("f{f}-r{room}-{i}-{j}"), [x, y, zj(&mut rng)])
                            })
                            .collect()
                    })
                    .collect();
                for i in 0..nx {
                    for j in 0..ny {
                        if i + 1 < nx {
                            b.edge(grid[i][j], grid[i + 1][j]);
                        }
                        if j + 1 < ny {
                            b.edge(grid[i][j], grid[i][j + 1]);
                        }
                        if i + 1 < nx && j + 1 < ny {
                            if rng.chance(p_diag) {
                                b.edge(grid[i][j], grid[i + 1][j + 1]);
                            }
                            if rng.chance(p_diag) {
                                b.edge(grid[i + 1][j], grid[i][j + 1]);
                            }
                        }
                        if i + 2 < nx && rng.chance(p_skip) {
                            b.edge(grid[i][j], grid[i + 2][j]);
                        }
                        if j + 2 < ny && rng.chance(p_skip) {
                            b.edge(grid[i][j], grid[i][j + 2]);
                        }
                    }
                }
                // Door to the corridor from a node of the row next to it, to
                // the nearest corridor node and sometimes the next nearest.
                let door = grid[rng.below(nx)][0];
                let mut near: Vec<(f64, usize)> = corridor
                    .iter()
                    .map(|&c| ((b.pos[c][0] - b.pos[door][0]).abs(), c))
                    .collect();
                near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                b.edge(door, near[0].1);
                if rng.chance(0.8) {
                    b.edge(door, near[1].1);
                }
                if let Some((pg, pny)) = &prev {
                    if rng.chance(p_conn) {
                        let j = rng.below(ny.min(*pny));
                        b.edge(pg[pg.len() - 1][j], grid[0][j]);
                    }
                }
                prev = Some((grid, ny));
                x0 += w;
            }
        }
    }
    // Stairs: a U-shaped flight west of the corridors, from the first
    // corridor node of floor f up to that of floor f + 1.
    let m = params.stair_nodes as usize;
    for f in 0..floors.saturating_sub(1) {
        let (lo, hi) = (corridor_start[f], corridor_start[f + 1]);
        let yc = 0.5 * cw;
        let (xs, run, gap) = (-0.3, 2.4, 0.6);
        let corners = [
            [xs, yc - gap],
            [xs - run, yc - gap],
            [xs - run, yc + gap],
            [xs, yc + gap],
        ];
        let total = 2.0 * run + 2.0 * gap;
        let z0 = b.pos[lo][2];
        let z1 = b.pos[hi][2];
        let mut last = lo;
        for k in 1..=m {
            let t = k as f64 / (m + 1) as f64;
            let mut a = t * total;
            let mut xy = corners[3];
            for seg in corners.windows(2) {
                let (ex, ey) = (seg[1][0] - seg[0][0], seg[1][1] - seg[0][1]);
                let len = (ex * ex + ey * ey).sqrt();
                if a <= len {
                    xy = [seg[0][0] + ex * a / len, seg[0][1] + ey * a / len];
                    break;
                }
                a -= len;
            }
            let node = b.node(format!("s{f}-{k}"), [xy[0], xy[1], z0 + t * (z1 - z0)]);
            b.edge(last, node);
            last = node;
        }
        b.edge(last, hi);
    }
    let positions = b
        .pos
        .iter()
        .map(|p| [p[0] as f32, p[1] as f32, p[2] as f32])
        .collect();
    let g = NavGraph::new(format!("house-{seed:016x}"), b.ids, positions, &b.edges);
    debug_assert_eq!(g.stats().components, 1);
    g
}
