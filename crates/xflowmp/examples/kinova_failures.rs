//! Diagnostic: which Kinova Gen3 samples stay infeasible after the planner's projection and
//! repair, and what the repairs cost in smoothness.
//!
//! Builds the planner as `cargo xtask verify --bench kinova --solver '<JSON>'` does (the
//! weights' recorded limits, the Gen3's joint and velocity limits with the recorded acceleration
//! limit, the shelf environment with the experts' SQP settings, default sampler settings with
//! the given solver) and plans the first test tasks (seed = task index, as `verify`). For every
//! sample whose final verdict is not a success it prints
//!
//! * the verdicts of the raw, projected and final motion, and whether the repair replaced it;
//! * the deepest `φ − δ` (m; negative: in collision) over design §8's check points (waypoints and
//!   `INTERPOLATED_POINTS` per segment) with the link sphere and the obstacle box, or the
//!   self-collision pair, there; the number of colliding segments (and final waypoint);
//! * the largest joint-limit excess (rad) and velocity ratio `max |q̇_j|/v_j` (joint, sample);
//! * for a sample the planner tried to repair, the same for what `CheckerEnvironment::repair`
//!   returns on its projected motion (the planner keeps a repair only when it is a success),
//!   and how the velocity-limited SQP fares from the sample and from that repair at weights
//!   `w × 1e-4 … 1e2` (an infeasible QP names the binding constraints).
//!
//! The summary gives the successes, the failures by cause, and the trajectory jerkiness
//! (`xflowmp_eval::jerkiness`, median and max) of every motion the repair replaced, next to the
//! same samples before repair and to the samples that needed none, and the repairs' TJ by the
//! route that made them (`xflowmp::RepairRoute`).
//!
//! `RAYON_NUM_THREADS=1 cargo run --release -p xflowmp --example kinova_failures -- fixtures/weights/kinova-xflowmp.safetensors [tasks=10] [samples=25] ['{"solver":"euler","steps":10}']`
use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Context;
use xflowmp::{CheckerEnvironment, DriftForm, Environment, Planner, SamplerSettings};
use xflowmp_bench::Bench;
use xflowmp_data::kinova_shelf::{shelf_expert_config, KinovaShelfConfig};
use xflowmp_eval::{jerkiness, judge_sample, SampleVerdict, GOAL_TOLERANCE};
use xflowmp_kinova::ContactKind;
use xflowmp_motion::{Channel, MotionLayout, Normaliser};
use xflowmp_world::checker::INTERPOLATED_POINTS;
use xflowmp_world::sqp::{repair_sqp_within_velocity, smooth_sqp_within_velocity};
use xflowmp_world::{CollisionChecker, ShelfChecker};

const USAGE: &str =
    "usage: kinova_failures <kinova weights.safetensors> [tasks=10] [samples=25] [solver JSON]";

const DEFAULT_SOLVER: &str = r#"{"solver":"euler","steps":10}"#;
type Env = CheckerEnvironment<ShelfChecker>;

/// Why the velocity-limited repair did not rescue a sample: the outcome of the velocity-limited
/// SQP from `start` (the projected sample, deviation objective; or the too-fast repair,
/// `smooth`: the motion's own smoothness, as the planner's second attempt) at several weights.
fn probe_velocity_limited(
    env: &Env,
    layout: &MotionLayout,
    start: &[f32],
    weight: f64,
    smooth: bool,
) {
    let Some(v_u) = env.repair_velocity_bound() else {
        return;
    };
    let q_ref = env.physical_positions(layout, start);
    let from = if smooth {
        "the too-fast repair, smoothed"
    } else {
        "the sample"
    };
    for factor in [1e-4, 1e-2, 1.0, 1e2] {
        let mut cfg = env.repair_config.clone();
        cfg.smoothing_weight = weight * factor;
        let attempt = if smooth {
            smooth_sqp_within_velocity(&env.checker, &q_ref, &cfg, &v_u)
        } else {
            repair_sqp_within_velocity(&env.checker, &q_ref, &cfg, &v_u)
        };
        match attempt {
            Ok((_, rounds)) => {
                println!("      velocity-limited SQP from {from}, w × {factor:e}: clear in {rounds} rounds")
            }
            Err(e) => println!("      velocity-limited SQP from {from}, w × {factor:e}: {e}"),
        }
    }
}

/// The Kinova environment of `xflowmp_bench::Bench::environment`, as its concrete type (the
/// example reads its checker).
fn environment(c: &ShelfChecker, n: &Normaliser) -> anyhow::Result<Env> {
    Ok(Env::new(c.clone(), n.clone(), "Kinova Gen3 shelf")
        .with_repair_config(shelf_expert_config().repair_config())
        .with_velocity_limits(c.velocity_limits()?)?)
}

/// The planner of `cargo xtask verify --bench kinova --solver <solver>`: the default sampler
/// settings with `--solver` alone, then `xflowmp_bench::load_planner(Bench::Kinova, …)`.
fn load_planner(weights: &str, solver: &str) -> anyhow::Result<Planner> {
    let mut settings = SamplerSettings {
        solver: serde_json::from_str(solver).with_context(|| format!("solver JSON '{solver}'"))?,
        ..SamplerSettings::default()
    };
    settings.form = if settings.solver.is_stochastic() {
        DriftForm::Sde
    } else {
        DriftForm::ProbabilityFlow
    };
    Ok(xflowmp_bench::load_planner(
        Bench::Kinova,
        Path::new(weights),
        Some(&settings),
    )?)
}

/// The closest checked pair at physical configuration `p`, from the scene's contacts.
fn closest_pair(checker: &ShelfChecker, p: &[f64]) -> anyhow::Result<String> {
    let (scene, kin) = (checker.scene(), checker.scene().checker());
    let contacts = kin.contacts(p, checker.clearance(p) + 1e-9)?;
    let Some(c) = contacts
        .iter()
        .min_by(|a, b| a.distance.total_cmp(&b.distance))
    else {
        return Ok("no checked pair".into());
    };
    let sphere = |i: usize| match kin.model().spheres().get(i) {
        Some(s) => {
            let link = scene.chain().links().get(s.link);
            let name = link.map_or("?", |l| l.name.as_str());
            format!("{name} sphere {i} (r {:.3})", s.sphere.radius)
        }
        None => format!("sphere {i}"),
    };
    Ok(match c.kind {
        ContactKind::Obstacle {
            sphere: s,
            obstacle: o,
        } => match scene.obstacles().get(o) {
            Some(b) => {
                let (t, h) = (b.pose.translation.vector, b.half_extents);
                let (t, h) = ([t[0], t[1], t[2]], [h[0], h[1], h[2]]);
                format!("{} vs box {o} (centre {t:.3?}, half {h:.3?})", sphere(s))
            }
            None => format!("{} vs box {o}", sphere(s)),
        },
        ContactKind::SelfCollision { a, b } => format!("self: {} vs {}", sphere(a), sphere(b)),
    })
}

/// What is wrong with one motion, beyond its verdict.
#[derive(Default)]
struct Detail {
    /// Deepest `φ − δ` over the check points, its segment and pair.
    depth: f64,
    segment: usize,
    pair: String,
    /// Segments (and final waypoint) with a point that is not free.
    colliding_segments: usize,
    /// Largest joint-limit excess (rad) and its joint.
    joint_excess: f64,
    excess_joint: usize,
    /// Largest `|q̇_j|/v_j`, its joint and sample.
    velocity_ratio: f64,
    velocity_at: (usize, usize),
}

/// Where a motion's position second difference peaks (normalised units): the sample, the joint,
/// and the joint's positions and first differences around it.
fn print_acceleration_peak(layout: &MotionLayout, m: &[f32]) {
    let (len, h) = (layout.len, layout.du());
    let mut best = (0.0f64, 0usize, 0usize);
    for j in 0..layout.dof {
        let q = layout.extract_f64(m, Channel::Position, j);
        for l in 1..len - 1 {
            let a = ((q[l + 1] - 2.0 * q[l] + q[l - 1]) / (h * h)).abs();
            if a > best.0 {
                best = (a, l, j);
            }
        }
    }
    let (a, l, j) = best;
    let q = layout.extract_f64(m, Channel::Position, j);
    let window = l.saturating_sub(4)..(l + 5).min(len);
    let qs: Vec<String> = window.clone().map(|i| format!("{:.4}", q[i])).collect();
    let vs: Vec<String> = window
        .skip(1)
        .map(|i| format!("{:.3}", (q[i] - q[i - 1]) / h))
        .collect();
    println!("    |q̈| peaks at {a:.0} (sample {l}, joint {j}); q {qs:?}; Δq/h {vs:?}");
}

/// The [`Detail`] of normalised motion `m`, in the environment's physical units.
fn detail(
    checker: &ShelfChecker,
    layout: &MotionLayout,
    n: &Normaliser,
    m: &[f32],
) -> anyhow::Result<Detail> {
    let (len, d) = (layout.len, layout.dof);
    let v_max = checker.velocity_limits()?;
    let mut physical = m.to_vec();
    n.denormalise_motion(layout, &mut physical)?;
    let mut q = Vec::with_capacity(len);
    for l in 0..len {
        let row: Vec<f32> = (0..d)
            .map(|j| m[layout.index(l, Channel::Position, j)])
            .collect();
        q.push(n.denormalise_position(&row)?);
    }
    let mut deepest = Vec::new();
    let mut x = Detail {
        depth: f64::INFINITY,
        ..Detail::default()
    };
    for l in 0..len {
        let mut points = vec![q[l].clone()];
        if let Some(b) = q.get(l + 1) {
            for i in 1..=INTERPOLATED_POINTS {
                let t = i as f64 / (INTERPOLATED_POINTS + 1) as f64;
                points.push(q[l].iter().zip(b).map(|(a, b)| a + t * (b - a)).collect());
            }
        }
        let mut hit = false;
        for p in points {
            hit |= !checker.is_free(&p);
            let phi = checker.clearance(&p) - checker.margin();
            if phi < x.depth {
                (x.depth, x.segment, deepest) = (phi, l, p);
            }
        }
        x.colliding_segments += usize::from(hit);
        for j in 0..d {
            let v = q[l][j];
            let excess = (v - checker.upper()[j]).max(checker.lower()[j] - v);
            if excess > x.joint_excess {
                (x.joint_excess, x.excess_joint) = (excess, j);
            }
            let ratio = (physical[layout.index(l, Channel::Velocity, j)] as f64).abs() / v_max[j];
            if ratio > x.velocity_ratio {
                (x.velocity_ratio, x.velocity_at) = (ratio, (j, l));
            }
        }
    }
    x.pair = closest_pair(checker, &deepest)?;
    Ok(x)
}

fn print_detail(indent: &str, x: &Detail) {
    println!(
        "{indent}deepest φ−δ {:+.4} m at segment {}: {}; {} colliding segment(s)",
        x.depth, x.segment, x.pair, x.colliding_segments
    );
    println!(
        "{indent}joint-limit excess {:.2e} rad (joint {}); max |q̇|/v {:.4} (joint {}, sample {})",
        x.joint_excess, x.excess_joint, x.velocity_ratio, x.velocity_at.0, x.velocity_at.1
    );
}

/// Why a verdict is not a success, as a short label.
fn cause(v: &SampleVerdict) -> String {
    let c: Vec<&str> = [
        (!v.collision_free, "collision"),
        (!v.within_limits, "limits"),
        (v.goal_error > GOAL_TOLERANCE, "goal"),
    ]
    .into_iter()
    .filter_map(|(bad, what)| bad.then_some(what))
    .collect();
    if c.is_empty() {
        "success".into()
    } else {
        c.join("+")
    }
}

fn verdict_str(v: Option<&SampleVerdict>) -> String {
    v.map_or("–".into(), |v| {
        format!("{:<16} goal error {:.1e}", cause(v), v.goal_error)
    })
}

/// `(median, max)` of `v` (`NaN` when empty).
fn median_max(v: &mut [f64]) -> (f64, f64) {
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => (f64::NAN, f64::NAN),
        k => ((v[(k - 1) / 2] + v[k / 2]) / 2.0, v[k - 1]),
    }
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    anyhow::ensure!((2..=5).contains(&args.len()), "{USAGE}");
    let count = |k: usize, default: usize| -> anyhow::Result<usize> {
        let n = args.get(k).map_or(Ok(default), |s| s.parse());
        let n = n.with_context(|| format!("argument {k} is not a count\n{USAGE}"))?;
        anyhow::ensure!(n > 0, "argument {k} must be > 0\n{USAGE}");
        Ok(n)
    };
    let (weights, tasks, n) = (&args[1], count(2, 10)?, count(3, 25)?);
    let solver_json = args.get(4).map_or(DEFAULT_SOLVER, String::as_str);

    let checker = ShelfChecker::gen3()?;
    let mut planner = load_planner(weights, solver_json)?;
    let layout = planner.layout();
    let d = layout.dof;
    anyhow::ensure!(
        d == checker.dof(),
        "the weights plan for d = {d}, not the Gen3's"
    );
    let normaliser = planner.normaliser().cloned().context("no normaliser")?;
    // The planner's environment, for the repair of a failed sample.
    let env = environment(&checker, &normaliser)?;
    let data = KinovaShelfConfig {
        progress: false,
        ..KinovaShelfConfig::default()
    }
    .load_or_generate()?;
    let mut groups = data.test.by_task();
    groups.truncate(tasks.min(groups.len()));
    println!(
        "{weights}: {} test tasks × {n} samples, solver {solver_json}, repair weight {:.0e}, \
         margin {} m, T {:.2} s",
        groups.len(),
        planner.settings.repair_weight,
        checker.margin(),
        normaliser.duration
    );

    let (mut total, mut successes, mut attempted) = (0, 0, 0);
    let mut causes = BTreeMap::<String, usize>::new();
    // TJ of the repaired motions, of the same samples before repair, of the samples not repaired.
    let (mut tj_repaired, mut tj_before, mut tj_other) = (vec![], vec![], vec![]);
    // TJ of the kept repairs by the route that made them (the repair is deterministic, so it is
    // re-run here to learn its route).
    let mut tj_by_route = BTreeMap::<String, Vec<f64>>::new();
    let t0 = std::time::Instant::now();
    for (k, g) in groups.iter().enumerate() {
        let plan = planner.plan(&g.task, n, k as u64)?;
        let b = plan.verdicts.len();
        anyhow::ensure!(
            plan.motions.batch() == b && plan.repaired.len() == b && plan.projected.batch() == b,
            "task {k}: plan of {} motions with {b} verdicts",
            plan.motions.batch()
        );
        let repaired = plan.repaired.iter().filter(|&&r| r).count();
        println!(
            "task {k}: {} of {b} succeed, {repaired} repaired, {:.1} s",
            plan.successes(),
            plan.timing.total_s
        );
        total += b;
        successes += plan.successes();
        for (i, v) in plan.verdicts.iter().enumerate() {
            let (m, projected) = (plan.motions.row_vec(i), plan.projected.row_vec(i));
            let pv = plan.projected_verdicts.get(i);
            let tried = pv.is_some_and(|p| !p.collision_free);
            attempted += usize::from(tried);
            if plan.repaired[i] {
                let tj = jerkiness(&layout, &m)?;
                tj_repaired.push(tj);
                tj_before.push(jerkiness(&layout, &projected)?);
                // The planner projects a repaired motion once more, so the final motion is not
                // the repair's output; the route is the re-run's.
                let route = match env.repair_with_route(
                    &layout,
                    &projected,
                    planner.settings.repair_weight,
                ) {
                    Ok((r, route)) => {
                        if tj > 1000.0 {
                            print_acceleration_peak(&layout, &r);
                            println!(
                                "  task {k} sample {i}: {route:?}, TJ {tj:.0} final, {:.0} as \
                                 repaired, {:.0} before",
                                jerkiness(&layout, &r)?,
                                jerkiness(&layout, &projected)?
                            );
                        }
                        format!("{route:?}")
                    }
                    Err(e) => format!("(re-run found none: {e})"),
                };
                tj_by_route.entry(route).or_default().push(tj);
            } else {
                tj_other.push(jerkiness(&layout, &m)?);
            }
            if v.success() {
                continue;
            }
            *causes.entry(cause(v)).or_default() += 1;
            println!("  task {k} sample {i} (repaired {}):", plan.repaired[i]);
            println!("    raw        {}", verdict_str(plan.raw_verdicts.get(i)));
            println!("    projected  {}", verdict_str(pv));
            println!("    final      {}", verdict_str(Some(v)));
            if let Some(Err(e)) = &plan.projection[i] {
                println!("    projection failed: {e}");
            }
            print_detail("    ", &detail(&checker, &layout, &normaliser, &m)?);
            if !tried || plan.repaired[i] {
                continue;
            }
            match env.repair(&layout, &projected, planner.settings.repair_weight) {
                Err(e) => println!("    repair     none found: {e}"),
                Ok(r) => {
                    let rv = judge_sample(&env, &layout, &plan.task, &r)?;
                    println!("    repair     {} (rejected)", verdict_str(Some(&rv)));
                    print_detail("      ", &detail(&checker, &layout, &normaliser, &r)?);
                    let w = planner.settings.repair_weight;
                    probe_velocity_limited(&env, &layout, &projected, w, false);
                    probe_velocity_limited(&env, &layout, &r, w, true);
                }
            }
        }
    }

    println!(
        "\nsummary ({:.0} s): {successes} / {total} succeed; failures by cause: {causes:?}",
        t0.elapsed().as_secs_f64()
    );
    let (rm, rx) = median_max(&mut tj_repaired);
    let (bm, bx) = median_max(&mut tj_before);
    let (om, ox) = median_max(&mut tj_other);
    println!(
        "repair attempted on {attempted} samples, kept on {}: TJ of the repaired motions median \
         {rm:.1}, max {rx:.1} (the same samples before repair: {bm:.1}, {bx:.1}; the {} samples \
         not repaired: {om:.1}, {ox:.1})",
        tj_repaired.len(),
        tj_other.len()
    );
    for (route, tjs) in &mut tj_by_route {
        let count = tjs.len();
        let mean = tjs.iter().sum::<f64>() / count as f64;
        let (m, x) = median_max(tjs);
        println!("  {route}: {count} repairs, TJ mean {mean:.1}, median {m:.1}, max {x:.1}");
    }
    Ok(())
}
