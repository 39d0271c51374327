//! RRT-Connect (Kuffner & LaValle 2000) over any [`CollisionChecker`], seeded.
//!
//! Written here rather than taken from the `rrt` 0.7 crate because that crate checks only the
//! points it adds (not the edges between them), draws its smoothing randomness from
//! `thread_rng` (not reproducible) and keeps its tree private; we need dense edge checks, a
//! seeded generator and the same code in 2-D and 7-D.

use rand::Rng;

use crate::checker::{check_endpoint, segment_is_free};
use crate::{CollisionChecker, WorldError};

/// Settings of [`rrt_connect`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RrtConfig {
    /// Extension step `ε`: a tree grows at most this far towards a sample.
    pub step: f64,
    /// Resolution of edge collision checks (points at most this far apart).
    pub resolution: f64,
    /// Iteration budget (samples drawn) before giving up.
    pub max_iterations: usize,
}

impl Default for RrtConfig {
    fn default() -> Self {
        Self {
            step: 0.1,
            resolution: 0.005,
            max_iterations: 20_000,
        }
    }
}

impl RrtConfig {
    /// Checks that the step and resolution are positive and finite and the budget is at least one
    /// iteration.
    pub fn validate(&self) -> Result<(), WorldError> {
        let ok = self.step.is_finite()
            && self.step > 0.0
            && self.resolution.is_finite()
            && self.resolution > 0.0
            && self.max_iterations > 0;
        if ok {
            Ok(())
        } else {
            Err(WorldError::InvalidConfig(format!(
                "RRT step {} and resolution {} must be positive and finite, iterations {} ≥ 1",
                self.step, self.resolution, self.max_iterations
            )))
        }
    }
}

/// One tree: flat node coordinates (`d` per node) and parent indices.
struct Tree {
    d: usize,
    nodes: Vec<f64>,
    parent: Vec<usize>,
}

impl Tree {
    fn new(root: &[f64]) -> Self {
        Self {
            d: root.len(),
            nodes: root.to_vec(),
            parent: vec![usize::MAX],
        }
    }

    fn node(&self, i: usize) -> &[f64] {
        &self.nodes[i * self.d..(i + 1) * self.d]
    }

    fn push(&mut self, q: &[f64], parent: usize) -> usize {
        self.nodes.extend_from_slice(q);
        self.parent.push(parent);
        self.parent.len() - 1
    }

    /// Nearest node by Euclidean distance. A linear scan: trees here hold hundreds to a few
    /// thousand nodes, where a k-d tree's rebuilds would not pay.
    fn nearest(&self, q: &[f64]) -> usize {
        let mut best = (f64::INFINITY, 0);
        for (i, n) in self.nodes.chunks_exact(self.d).enumerate() {
            let d2: f64 = n.iter().zip(q).map(|(a, b)| (a - b) * (a - b)).sum();
            if d2 < best.0 {
                best = (d2, i);
            }
        }
        best.1
    }

    /// Root-to-node path.
    fn path_to(&self, mut i: usize) -> Vec<Vec<f64>> {
        let mut p = vec![self.node(i).to_vec()];
        while self.parent[i] != usize::MAX {
            i = self.parent[i];
            p.push(self.node(i).to_vec());
        }
        p.reverse();
        p
    }
}

enum Extend {
    Reached(usize),
    Advanced(usize),
    Trapped,
}

/// Moves at most `step` from the nearest node towards `target` if that edge is free.
fn extend<C: CollisionChecker + ?Sized>(
    checker: &C,
    tree: &mut Tree,
    target: &[f64],
    cfg: &RrtConfig,
) -> Extend {
    let near = tree.nearest(target);
    let from = tree.node(near).to_vec();
    let dist: f64 = from
        .iter()
        .zip(target)
        .map(|(a, b)| (a - b) * (a - b))
        .sum::<f64>()
        .sqrt();
    let (new, reached) = if dist <= cfg.step {
        (target.to_vec(), true)
    } else {
        let t = cfg.step / dist;
        (
            from.iter()
                .zip(target)
                .map(|(a, b)| a + t * (b - a))
                .collect(),
            false,
        )
    };
    if !segment_is_free(checker, &from, &new, cfg.resolution) {
        return Extend::Trapped;
    }
    let id = tree.push(&new, near);
    if reached {
        Extend::Reached(id)
    } else {
        Extend::Advanced(id)
    }
}

/// Plans a collision-free polyline from `start` to `goal` (both included, exactly) with
/// RRT-Connect: samples uniformly in the checker's bounds, extends one tree by at most `ε`,
/// greedily connects the other tree to the new node, and swaps the trees' roles.
///
/// Every edge of the result is free at the configured resolution. Errors: endpoints of the
/// wrong dimension, outside the bounds or in collision; no path within the budget.
pub fn rrt_connect<C: CollisionChecker + ?Sized, R: Rng>(
    checker: &C,
    start: &[f64],
    goal: &[f64],
    cfg: &RrtConfig,
    rng: &mut R,
) -> Result<Vec<Vec<f64>>, WorldError> {
    cfg.validate()?;
    check_endpoint(checker, "start", start)?;
    check_endpoint(checker, "goal", goal)?;
    if segment_is_free(checker, start, goal, cfg.resolution) {
        return Ok(vec![start.to_vec(), goal.to_vec()]);
    }
    let (lo, hi) = (checker.lower().to_vec(), checker.upper().to_vec());
    let mut a = Tree::new(start);
    let mut b = Tree::new(goal);
    // `a_is_start` tracks which tree is rooted at the start after swaps.
    let mut a_is_start = true;
    let mut sample = vec![0.0; start.len()];
    for _ in 0..cfg.max_iterations {
        for (s, (l, h)) in sample.iter_mut().zip(lo.iter().zip(&hi)) {
            *s = rng.gen_range(*l..=*h);
        }
        if !checker.is_free(&sample) {
            continue;
        }
        let new_a = match extend(checker, &mut a, &sample, cfg) {
            Extend::Trapped => None,
            Extend::Reached(i) | Extend::Advanced(i) => Some(i),
        };
        if let Some(ia) = new_a {
            let target = a.node(ia).to_vec();
            // Connect: keep extending b towards the new node until reached or trapped.
            loop {
                match extend(checker, &mut b, &target, cfg) {
                    Extend::Advanced(_) => continue,
                    Extend::Trapped => break,
                    Extend::Reached(ib) => {
                        let mut pa = a.path_to(ia);
                        let mut pb = b.path_to(ib);
                        pb.reverse();
                        // pb starts with the connection node, equal to pa's last.
                        pa.extend(pb.into_iter().skip(1));
                        if !a_is_start {
                            pa.reverse();
                        }
                        // The roots are the exact endpoints.
                        let n = pa.len();
                        pa[0] = start.to_vec();
                        pa[n - 1] = goal.to_vec();
                        return Ok(pa);
                    }
                }
            }
        }
        std::mem::swap(&mut a, &mut b);
        a_is_start = !a_is_start;
    }
    Err(WorldError::NoPath {
        iterations: cfg.max_iterations,
    })
}

/// Path length `Σ ‖p_{i+1} − p_i‖` of a polyline.
pub fn path_length(path: &[Vec<f64>]) -> f64 {
    path.windows(2)
        .map(|w| {
            w[0].iter()
                .zip(&w[1])
                .map(|(a, b)| (a - b) * (a - b))
                .sum::<f64>()
                .sqrt()
        })
        .sum()
}

/// Greedy shortcutting: from each kept vertex jump to the furthest later vertex that a free
/// straight segment reaches. Removes the loops and detours RRT leaves, in `O(n²)` segment
/// checks for `n` vertices; the endpoints are kept and the length never grows.
pub fn shortcut_greedy<C: CollisionChecker + ?Sized>(
    checker: &C,
    path: &[Vec<f64>],
    resolution: f64,
) -> Vec<Vec<f64>> {
    if path.len() < 3 {
        return path.to_vec();
    }
    let mut out = vec![path[0].clone()];
    let mut i = 0;
    while i + 1 < path.len() {
        let mut j = path.len() - 1;
        while j > i + 1 && !segment_is_free(checker, &path[i], &path[j], resolution) {
            j -= 1;
        }
        out.push(path[j].clone());
        i = j;
    }
    out
}

/// Random shortcutting, seeded: `rounds` times pick two points on the polyline (at uniformly
/// drawn arc lengths) and replace the stretch between them by a straight segment when that
/// segment is free. Endpoints are kept exactly; the length never grows.
pub fn shortcut<C: CollisionChecker + ?Sized, R: Rng>(
    checker: &C,
    path: &[Vec<f64>],
    rounds: usize,
    resolution: f64,
    rng: &mut R,
) -> Vec<Vec<f64>> {
    let mut p = path.to_vec();
    for _ in 0..rounds {
        if p.len() < 3 {
            break;
        }
        let total = path_length(&p);
        if total <= 0.0 {
            break;
        }
        let (mut s1, mut s2) = (rng.gen_range(0.0..total), rng.gen_range(0.0..total));
        if s1 > s2 {
            std::mem::swap(&mut s1, &mut s2);
        }
        let (i1, q1) = point_at(&p, s1);
        let (i2, q2) = point_at(&p, s2);
        // Points on the same segment: nothing to gain.
        if i1 == i2 {
            continue;
        }
        if segment_is_free(checker, &q1, &q2, resolution) {
            let mut np = p[..=i1].to_vec();
            np.push(q1);
            np.push(q2);
            np.extend_from_slice(&p[i2 + 1..]);
            np.dedup_by(|a, b| a == b);
            p = np;
        }
    }
    p
}

/// The point at arc length `s` and the index of the segment it lies on.
fn point_at(p: &[Vec<f64>], s: f64) -> (usize, Vec<f64>) {
    let mut acc = 0.0;
    for i in 0..p.len() - 1 {
        let seg = p[i]
            .iter()
            .zip(&p[i + 1])
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
            .sqrt();
        if acc + seg >= s && seg > 0.0 {
            let t = ((s - acc) / seg).clamp(0.0, 1.0);
            let q = p[i]
                .iter()
                .zip(&p[i + 1])
                .map(|(a, b)| a + t * (b - a))
                .collect();
            return (i, q);
        }
        acc += seg;
    }
    let n = p.len();
    (n - 2, p[n - 1].clone())
}
