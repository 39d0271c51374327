//! `cargo xtask bench`: our networks, planner and training step against a PyTorch
//! re-implementation of the same U-Net on the same weights (issue #9). Opt-in, never in CI.
//!
//! 1. A Python virtual environment `target/bench-venv` with `torch`, `safetensors` and `numpy`
//!    from PyPI is created when missing (the torch wheel and its dependencies are several GB).
//! 2. `bench/torch_bench.py` runs as a worker answering one JSON command a line; it builds
//!    its networks with `bench/torch_unet.py` from our safetensors files, unchanged.
//! 3. Cross-check: the field and score nets of the shipped RobotPointMass model, L = 256, batch
//!    1 and 25, same inputs in both frameworks; a relative error above 1e-4 stops the run.
//! 4. Timings, ours and torch alternately (A B A B …), equal thread counts; the f32 matmul
//!    peak of both on the same threads; FLOPs per call counted from the architecture.
//! 5. `target/bench/bench.json` (and `bench-meta.json`: threads, load, machine), atomically.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{ensure, Context};
use serde_json::{json, Value};
use xflowmp_bench::perf::{
    busy_fraction, cpu_model, cross_check, forward_case, loadavg, measure, our_peak, plan_case,
    python, random_l1000_model, report, train_case, Worker, MAX_REL_ERR,
};
use xflowmp_bench::{shipped_weights, workspace_root, write_atomic, Bench};
use xflowmp_bridge::Method;
use xflowmp_nets::Model;

/// Options of `bench`.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// Threads for both sides (rayon's pool and torch.set_num_threads); default: all cores.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Timed pairs (ours, torch) of every network-forward case; planning and training cases
    /// take a third of this (at least 3).
    #[arg(long, default_value_t = 30)]
    pub reps: usize,
    /// Python interpreter with torch and safetensors (default: target/bench-venv, created when
    /// missing).
    #[arg(long)]
    pub python: Option<PathBuf>,
    /// Output folder (default: target/bench).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Run only the cases whose names start with one of these comma-separated prefixes (e.g.
    /// `forward,plan_rpm_b1`); the cross-check always runs.
    #[arg(long, value_delimiter = ',')]
    pub only: Vec<String>,
}

/// Runs the benchmark.
pub fn run(args: BenchArgs) -> anyhow::Result<()> {
    let root = workspace_root();
    let threads = args
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    ensure!(threads > 0, "--threads must be at least 1");
    ensure!(args.reps > 0, "--reps must be at least 1");
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global()
        .context("building the rayon pool")?;
    let out_dir = args
        .out
        .clone()
        .unwrap_or_else(|| root.join("target/bench"));
    std::fs::create_dir_all(&out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    // The learned planner against the expert planner needs neither torch nor the cross-check.
    if !args.only.is_empty() && args.only.iter().all(|p| p.starts_with("vs_expert")) {
        let path = out_dir.join("bench.json");
        let mut out: BTreeMap<String, Value> = std::fs::read_to_string(&path)
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or_default();
        vs_expert_cases(&args.only, &mut out)?;
        write_atomic(&path, serde_json::to_string_pretty(&out)?.as_bytes())?;
        eprintln!("updated {}", path.display());
        return Ok(());
    }
    let py = python(&root, args.python.clone())?;
    let load_start = loadavg();
    let busy = busy_fraction(Duration::from_secs(2));
    eprintln!(
        "machine: {} ({} threads here), load average {load_start}, {} of the CPU busy before the start",
        cpu_model(),
        threads,
        busy.map_or("unknown".into(), |b| format!("{:.0} %", 100.0 * b))
    );
    if busy.is_some_and(|b| b > 0.1) {
        eprintln!(
            "warning: the machine is busy; torch's OpenMP threads slow down far more than ours \
             under contention, so the ratios below flatter us"
        );
    }

    let mut w = Worker::start(&py, &root.join("bench"), threads)?;
    let info = w.call(json!({"cmd": "init", "threads": threads}))?;
    eprintln!(
        "torch {info}; ours: rayon {} threads",
        rayon::current_num_threads()
    );
    ensure!(
        info.get("threads").and_then(Value::as_u64) == Some(threads as u64),
        "torch runs {} threads, ours {threads}",
        info["threads"]
    );

    // 1. cross-check on the shipped model
    let weights = shipped_weights(Bench::Rpm, Method::XFlowMp);
    let model = Model::load(&weights).with_context(|| format!("loading {}", weights.display()))?;
    let layout = model.layout;
    let mut nets = vec![("field.", &model.field)];
    if let Some(s) = &model.score {
        nets.push(("score.", s));
    }
    for (prefix, net) in &nets {
        for b in [1, 25] {
            let e = cross_check(&mut w, net, &weights, prefix, layout, b, &out_dir)?;
            let ok = e <= MAX_REL_ERR;
            eprintln!(
                "cross-check {prefix:<7} L = {} B = {b:<2}: ‖ours − torch‖/‖torch‖ = {e:.2e} {}",
                layout.len,
                if ok { "ok" } else { "FAILED" }
            );
            ensure!(
                ok,
                "cross-check failed: {prefix} B = {b} relative error {e:.3e} > {MAX_REL_ERR:e}"
            );
        }
    }

    // 2. peak
    let peak = our_peak(1024, 15);
    let tpeak = w.call(json!({"cmd": "peak", "n": 1024, "reps": 15}))?;
    let torch_peak = tpeak["gflops"].as_f64().unwrap_or(f64::NAN);
    eprintln!("f32 matmul 1024³, {threads} threads: ours (gemm) {peak:.0} GFLOP/s, torch {torch_peak:.0} GFLOP/s");

    // the L = 1000 net: LASA's preset, random weights, through our own writer
    let w1000 = out_dir.join("random-l1000.safetensors");
    let m1000 = random_l1000_model(layout.dof, &w1000)?;

    let reps = args.reps;
    let selected =
        |name: &str| args.only.is_empty() || args.only.iter().any(|p| name.starts_with(p.as_str()));
    let slow_reps = (reps / 3).max(3);
    let mut results = Vec::new();

    // 3. network forwards
    for (len, b, net, file) in [
        (256usize, 1usize, &model.field, &weights),
        (256, 25, &model.field, &weights),
        (1000, 1, &m1000.field, &w1000),
    ] {
        if selected(&format!("forward_l{len}_b{b}")) {
            let case = forward_case(&mut w, net, file, (len, layout.dof, b), reps)?;
            results.push(measure(&mut w, case)?);
        }
    }

    // 4. planning: one RobotPointMass task, RK4 × 10, probability flow (the planner's default)
    for (n, project) in [(1usize, false), (1, true), (25, false), (25, true)] {
        if selected(&format!(
            "plan_rpm_b{n}{}",
            if project { "_proj" } else { "" }
        )) {
            let case = plan_case(&mut w, &model, &weights, n, project, slow_reps)?;
            results.push(measure(&mut w, case)?);
        }
    }

    // 5. one flow-matching training step at batch 32 (field net only)
    if selected("train_fm_b32") {
        let case = train_case(&mut w, &model, &weights, 32, slow_reps)?;
        results.push(measure(&mut w, case)?);
    }
    let load_end = loadavg();
    drop(w);

    // 6. report
    println!(
        "\n{threads} threads; f32 matmul peak ours {peak:.0} GFLOP/s, torch {torch_peak:.0}; load average {load_start} → {load_end}\n"
    );
    let (table, mut out, meta_cases) = report(&results, peak);
    print!("{table}");
    vs_expert_cases(&args.only, &mut out)?;
    let path = out_dir.join("bench.json");
    write_atomic(&path, serde_json::to_string_pretty(&out)?.as_bytes())?;
    let meta = json!({
        "threads": threads, "cpu": cpu_model(), "load_average_start": load_start,
        "busy_before_start": busy,
        "load_average_end": load_end, "torch": info, "peak_gflops_ours": peak,
        "peak_gflops_torch": torch_peak, "gflops_means": "dense FLOPs of one call of the case \
        (2 × multiply-adds of every convolution and linear layer; planning: 4 × steps forwards; \
        training: 3 × one forward)", "cases": meta_cases,
    });
    write_atomic(
        &out_dir.join("bench-meta.json"),
        serde_json::to_string_pretty(&meta)?.as_bytes(),
    )?;
    eprintln!("wrote {} and bench-meta.json", path.display());
    Ok(())
}

/// The cases `vs_expert_rpm` and `vs_expert_kinova` that `only` selects (all when empty),
/// measured, printed and inserted into `out`.
fn vs_expert_cases(only: &[String], out: &mut BTreeMap<String, Value>) -> anyhow::Result<()> {
    for bench in [Bench::Rpm, Bench::Kinova] {
        let name = format!("vs_expert_{}", bench.key());
        if !(only.is_empty() || only.iter().any(|p| name.starts_with(p.as_str()))) {
            continue;
        }
        let v = xflowmp_bench::vs_expert::measure(bench, 0)?;
        println!(
            "{name}: ours {:.3} s (median per task), expert planner {:.3} s per task, ratio \
             {:.2}; feasible: ours {:.1} %, experts {:.1} %; without the repair ours {:.3} s, \
             {:.1} % feasible ({} tasks × {} motions, {} threads)",
            v["ours_s"].as_f64().unwrap_or(f64::NAN),
            v["expert_s"].as_f64().unwrap_or(f64::NAN),
            v["ratio"].as_f64().unwrap_or(f64::NAN),
            100.0 * v["ours_feasible"].as_f64().unwrap_or(f64::NAN),
            100.0 * v["expert_feasible"].as_f64().unwrap_or(f64::NAN),
            v["ours_no_repair_s"].as_f64().unwrap_or(f64::NAN),
            100.0 * v["ours_no_repair_feasible"].as_f64().unwrap_or(f64::NAN),
            v["tasks"],
            v["motions_per_task"],
            v["threads"]
        );
        out.insert(name, v);
    }
    Ok(())
}
