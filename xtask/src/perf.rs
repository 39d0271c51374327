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
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, ensure, Context};
use faer::Mat;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde_json::{json, Value};
use xflowmp::{Planner, SamplerSettings};
use xflowmp_bridge::{Bridge, Method};
use xflowmp_integrate::SolverConfig;
use xflowmp_motion::{ChannelScale, MotionBatch, MotionLayout, Task};
use xflowmp_nets::kernels::matmul::{matmul, View};
use xflowmp_nets::kernels::Par;
use xflowmp_nets::{FastNet, MemorySource, Model, Network, TrainConfig, Trainer, UNetConfig};

use crate::bench::{shipped_weights, workspace_root, Bench};

/// Largest relative error `‖ours − torch‖/‖torch‖` the cross-check accepts.
const MAX_REL_ERR: f64 = 1e-4;
/// Pause between two measurements, so that spinning worker threads of one side (rayon,
/// OpenMP) have gone to sleep before the other side starts.
const PAUSE: Duration = Duration::from_millis(30);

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

/// Order statistics of one side's timings.
#[derive(Debug, Clone, Copy)]
struct Stats {
    median: f64,
    p25: f64,
    p75: f64,
    min: f64,
    max: f64,
}

impl Stats {
    fn of(v: &[f64]) -> Self {
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        let q = |p: f64| {
            let x = p * (s.len() - 1) as f64;
            let (i, f) = (x.floor() as usize, x - x.floor());
            let j = (i + 1).min(s.len() - 1);
            s[i] * (1.0 - f) + s[j] * f
        };
        Self {
            median: q(0.5),
            p25: q(0.25),
            p75: q(0.75),
            min: s[0],
            max: s[s.len() - 1],
        }
    }
    fn json(&self) -> Value {
        json!({"median": self.median, "p25": self.p25, "p75": self.p75,
               "min": self.min, "max": self.max})
    }
}

/// The torch worker process.
struct Worker {
    child: Child,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
}

impl Worker {
    fn start(python: &Path, bench_dir: &Path, threads: usize) -> anyhow::Result<Self> {
        let script = bench_dir.join("torch_bench.py");
        ensure!(
            script.exists(),
            "{} is missing (run from a checkout of the workspace)",
            script.display()
        );
        let t = threads.to_string();
        let mut child = Command::new(python)
            .arg(&script)
            .current_dir(bench_dir)
            .env("OMP_NUM_THREADS", &t)
            .env("MKL_NUM_THREADS", &t)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .with_context(|| format!("starting {} {}", python.display(), script.display()))?;
        let stdin = child.stdin.take().context("worker stdin")?;
        let stdout = BufReader::new(child.stdout.take().context("worker stdout")?);
        Ok(Self {
            child,
            stdin,
            stdout,
        })
    }

    /// Sends one command and returns its answer; an `error` answer becomes an error.
    fn call(&mut self, req: Value) -> anyhow::Result<Value> {
        writeln!(self.stdin, "{req}").context("writing to the torch worker")?;
        self.stdin.flush()?;
        let mut line = String::new();
        let n = self
            .stdout
            .read_line(&mut line)
            .context("reading from the torch worker")?;
        ensure!(n > 0, "the torch worker exited (its error is above)");
        let v: Value = serde_json::from_str(&line)
            .with_context(|| format!("torch worker answered '{}'", line.trim()))?;
        if let Some(e) = v.get("error") {
            bail!("torch worker, on {req}: {e}");
        }
        Ok(v)
    }

    fn num(&mut self, req: Value, key: &str) -> anyhow::Result<f64> {
        let v = self.call(req)?;
        v.get(key)
            .and_then(Value::as_f64)
            .with_context(|| format!("torch worker answer {v} has no number '{key}'"))
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        let _ = writeln!(self.stdin, "{}", json!({"cmd": "quit"}));
        let _ = self.stdin.flush();
        let _ = self.child.wait();
    }
}

/// The venv's interpreter, creating the venv (`python3 -m venv` + `pip install`) when missing.
fn python(root: &Path, given: Option<PathBuf>) -> anyhow::Result<PathBuf> {
    if let Some(p) = given {
        return Ok(p);
    }
    let venv = root.join("target/bench-venv");
    let py = venv.join("bin/python");
    let has_torch = |py: &Path| {
        Command::new(py)
            .args(["-c", "import torch, safetensors, numpy"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .map(|s| s.success())
            .unwrap_or(false)
    };
    if py.exists() && has_torch(&py) {
        return Ok(py);
    }
    if !py.exists() {
        eprintln!("creating {} (python3 -m venv)", venv.display());
        let st = Command::new("python3")
            .args(["-m", "venv"])
            .arg(&venv)
            .status()
            .context("running python3 -m venv (is python3 with venv installed?)")?;
        ensure!(st.success(), "python3 -m venv {} failed", venv.display());
    }
    eprintln!(
        "installing torch, safetensors, numpy from PyPI into {} (several GB; minutes)",
        venv.display()
    );
    let st = Command::new(venv.join("bin/pip"))
        .args(["install", "torch", "safetensors", "numpy"])
        .status()
        .context("running pip install")?;
    ensure!(st.success(), "pip install torch safetensors numpy failed");
    ensure!(
        has_torch(&py),
        "{} still cannot import torch, safetensors and numpy",
        py.display()
    );
    Ok(py)
}

fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "unknown".into())
}

/// Fraction of the machine's CPU time spent busy over `dt` (from `/proc/stat`), before the
/// benchmark starts: what other processes are using.
fn busy_fraction(dt: Duration) -> Option<f64> {
    let read = || -> Option<(u64, u64)> {
        let s = std::fs::read_to_string("/proc/stat").ok()?;
        let v: Vec<u64> = s
            .lines()
            .next()?
            .split_whitespace()
            .skip(1)
            .filter_map(|x| x.parse().ok())
            .collect();
        let idle = v.get(3)? + v.get(4).copied().unwrap_or(0);
        Some((v.iter().sum(), idle))
    };
    let (t0, i0) = read()?;
    std::thread::sleep(dt);
    let (t1, i1) = read()?;
    let total = t1.checked_sub(t0)?.max(1);
    Some(1.0 - i1.saturating_sub(i0) as f64 / total as f64)
}

/// The CPU's model name from `/proc/cpuinfo` (Linux; "unknown" elsewhere).
pub fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}

/// `sample::write_atomic` for text.
fn write_atomic(path: &Path, text: &str) -> anyhow::Result<()> {
    crate::sample::write_atomic(path, text.as_bytes())
}

/// Our f32 matmul rate, `n³` with the gemm crate on the rayon pool (the nets' own entry
/// point): median of `reps` calls, in GFLOP/s.
fn our_peak(n: usize, reps: usize) -> f64 {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let a: Vec<f32> = (0..n * n).map(|_| rng.sample(StandardNormal)).collect();
    let b: Vec<f32> = (0..n * n).map(|_| rng.sample(StandardNormal)).collect();
    let mut c = vec![0f32; n * n];
    let mut run = || {
        let t0 = Instant::now();
        matmul(
            n,
            n,
            n,
            &mut c,
            n,
            false,
            View::rm(&a, n),
            View::rm(&b, n),
            Par::Rayon,
        );
        t0.elapsed().as_secs_f64()
    };
    run();
    let t: Vec<f64> = (0..reps).map(|_| run()).collect();
    2.0 * (n as f64).powi(3) / Stats::of(&t).median / 1e9
}

/// Random rows `b × width` and tasks of dimension `2d`, seeded.
fn random_inputs(b: usize, width: usize, dof: usize, seed: u64) -> (Mat<f32>, Vec<f32>, Vec<Task>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let x = Mat::from_fn(b, width, |_, _| rng.sample::<f32, _>(StandardNormal));
    let s: Vec<f32> = (0..b).map(|_| rng.gen_range(0.02f32..0.98)).collect();
    let tasks = (0..b)
        .map(|_| {
            let p = |rng: &mut ChaCha8Rng| (0..dof).map(|_| rng.gen_range(-0.9f32..0.9)).collect();
            let (st, g) = (p(&mut rng), p(&mut rng));
            Task {
                start: st,
                goal: g,
                class_id: None,
            }
        })
        .collect();
    (x, s, tasks)
}

/// Row-major copy of a faer matrix.
fn rows(m: &Mat<f32>) -> Vec<f32> {
    let mut v = Vec::with_capacity(m.nrows() * m.ncols());
    for i in 0..m.nrows() {
        for k in 0..m.ncols() {
            v.push(m[(i, k)]);
        }
    }
    v
}

/// Writes f32 tensors to a safetensors file (the cross-check's input/output exchange).
fn write_tensors(path: &Path, t: &[(&str, Vec<usize>, &[f32])]) -> anyhow::Result<()> {
    use safetensors::tensor::{Dtype, TensorView};
    let bytes: Vec<Vec<u8>> = t
        .iter()
        .map(|(_, _, v)| v.iter().flat_map(|x| x.to_le_bytes()).collect())
        .collect();
    let views = t
        .iter()
        .zip(&bytes)
        .map(|((n, shape, _), b)| {
            TensorView::new(Dtype::F32, shape.clone(), b)
                .map(|v| (n.to_string(), v))
                .map_err(|e| anyhow::anyhow!("tensor {n}: {e}"))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    safetensors::serialize_to_file(views, &None, path)
        .map_err(|e| anyhow::anyhow!("writing {}: {e}", path.display()))
}

/// One cross-check: our FastNet against torch on the same inputs.
fn cross_check(
    w: &mut Worker,
    net: &Network<f32>,
    weights: &Path,
    prefix: &str,
    layout: MotionLayout,
    b: usize,
    dir: &Path,
) -> anyhow::Result<f64> {
    let width = layout.width();
    let (x, s, tasks) = random_inputs(b, width, layout.dof, 7 + b as u64);
    let mut fast = FastNet::new(net);
    let mut out = Mat::<f32>::zeros(b, width);
    fast.forward(x.as_ref(), &s, &tasks, out.as_mut())?;
    let task: Vec<f32> = tasks
        .iter()
        .flat_map(|t| t.start.iter().chain(&t.goal).copied())
        .collect();
    let io = dir.join(format!(
        "check-{}b{b}.safetensors",
        prefix.replace('.', "-")
    ));
    let (xr, yr) = (rows(&x), rows(&out));
    write_tensors(
        &io,
        &[
            ("x", vec![b, width], &xr),
            ("s", vec![b], &s),
            ("task", vec![b, 2 * layout.dof], &task),
            ("ours", vec![b, width], &yr),
        ],
    )?;
    let e = w.num(
        json!({"cmd": "check", "weights": weights, "prefix": prefix, "io": io}),
        "rel_err",
    )?;
    let _ = std::fs::remove_file(&io);
    Ok(e)
}

/// One benchmark case: our closure and the torch worker's case of the same name.
struct Case<'a> {
    name: String,
    what: String,
    gflop: f64,
    reps: usize,
    ours: Box<dyn FnMut() -> anyhow::Result<()> + 'a>,
}

struct Measured {
    name: String,
    what: String,
    gflop: f64,
    ours: Stats,
    torch: Stats,
}

/// Alternates ours and torch (A B A B …) `reps` times after one warm-up of ours (torch's
/// warm-up ran at setup).
fn measure(w: &mut Worker, mut c: Case<'_>) -> anyhow::Result<Measured> {
    (c.ours)()?;
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for _ in 0..c.reps {
        std::thread::sleep(PAUSE);
        let t0 = Instant::now();
        (c.ours)()?;
        a.push(t0.elapsed().as_secs_f64());
        std::thread::sleep(PAUSE);
        b.push(w.num(json!({"cmd": "run", "case": c.name}), "s")?);
    }
    let m = Measured {
        name: c.name,
        what: c.what,
        gflop: c.gflop,
        ours: Stats::of(&a),
        torch: Stats::of(&b),
    };
    eprintln!(
        "  {:<22} ours {:>9.2} ms [{:.2}–{:.2}]   torch {:>9.2} ms [{:.2}–{:.2}]   ratio {:.2}",
        m.name,
        m.ours.median * 1e3,
        m.ours.p25 * 1e3,
        m.ours.p75 * 1e3,
        m.torch.median * 1e3,
        m.torch.p25 * 1e3,
        m.torch.p75 * 1e3,
        m.torch.median / m.ours.median
    );
    Ok(m)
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
        write_atomic(&path, &serde_json::to_string_pretty(&out)?)?;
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
    let l1000 = MotionLayout::new(1000, layout.dof)?;
    let cfg1000 = UNetConfig::preset(Bench::Lasa.default_preset(), l1000, 0);
    let m1000 = Model {
        field: Network::new(&cfg1000, 11)?,
        score: None,
        bridge: Bridge::preset(Method::Fm),
        layout: l1000,
        space: xflowmp_motion::MotionSpace::Grid,
        normaliser: None,
        channel_scale: ChannelScale::IDENTITY,
        info: Default::default(),
    };
    let w1000 = out_dir.join("random-l1000.safetensors");
    m1000.save(&w1000)?;

    let reps = args.reps;
    let selected =
        |name: &str| args.only.is_empty() || args.only.iter().any(|p| name.starts_with(p.as_str()));
    let slow_reps = (reps / 3).max(3);
    let unet = model.field.unet().clone();
    let gflop = |macs: usize| 2.0 * macs as f64 / 1e9;
    let mut results = Vec::new();

    // 3. network forwards
    for (len, b, net, file) in [
        (256usize, 1usize, &model.field, &weights),
        (256, 25, &model.field, &weights),
        (1000, 1, &m1000.field, &w1000),
    ] {
        let name = format!("forward_l{len}_b{b}");
        if !selected(&name) {
            continue;
        }
        w.call(
            json!({"cmd": "setup", "case": name, "kind": "forward", "weights": file,
                      "prefix": "field.", "batch": b, "len": len}),
        )?;
        let lay = MotionLayout::new(len, layout.dof)?;
        let (x, s, tasks) = random_inputs(b, lay.width(), lay.dof, 1);
        let mut fast = FastNet::new(net);
        let mut out = Mat::<f32>::zeros(b, lay.width());
        let case = Case {
            name,
            what: format!("field net forward, L = {len}, B = {b}"),
            gflop: gflop(net.unet().macs(b, len)),
            reps,
            ours: Box::new(move || {
                fast.forward(x.as_ref(), &s, &tasks, out.as_mut())?;
                Ok(())
            }),
        };
        results.push(measure(&mut w, case)?);
    }

    // 4. planning: one RobotPointMass task, RK4 × 10, probability flow (the planner's default)
    let normaliser = model
        .normaliser
        .clone()
        .context("the shipped weights record no normaliser")?;
    let task = Task::new(
        normaliser.normalise_position(&[-0.9, -0.9])?,
        normaliser.normalise_position(&[0.9, 0.9])?,
    )?;
    let defaults = SamplerSettings::default();
    let steps = match defaults.solver {
        SolverConfig::Rk4 { steps } => steps,
        ref other => bail!("the planner's default solver is {other:?}, the torch loop is RK4"),
    };
    for (n, project) in [(1usize, false), (1, true), (25, false), (25, true)] {
        let name = format!("plan_rpm_b{n}{}", if project { "_proj" } else { "" });
        if !selected(&name) {
            continue;
        }
        w.call(
            json!({"cmd": "setup", "case": name, "kind": "plan", "weights": weights,
                      "n": n, "steps": steps, "s_range": [defaults.s_range.0, defaults.s_range.1],
                      "start": task.start, "goal": task.goal}),
        )?;
        let settings = SamplerSettings {
            project,
            repair: false,
            ..defaults.clone()
        };
        let mut planner = Planner::from_model(model.clone(), settings)?;
        let t = task.clone();
        let mut seed = 0;
        let case = Case {
            name,
            what: format!(
                "plan one RPM task, {n} samples, RK4 × {steps}, {}",
                if project {
                    "ours with projection, torch without"
                } else {
                    "no projection"
                }
            ),
            gflop: 4.0 * steps as f64 * gflop(unet.macs(n, layout.len)),
            reps: slow_reps,
            ours: Box::new(move || {
                seed += 1;
                planner.plan(&t, n, seed)?;
                Ok(())
            }),
        };
        results.push(measure(&mut w, case)?);
    }

    // 5. one flow-matching training step at batch 32 (field net only)
    if selected("train_fm_b32") {
        let b = 32;
        w.call(
            json!({"cmd": "setup", "case": "train_fm_b32", "kind": "train",
                      "weights": weights, "batch": b, "len": layout.len}),
        )?;
        let arch = model.field.config().clone();
        let cfg = TrainConfig {
            batch_size: b,
            progress: false,
            checkpoint_every: 0,
            ..TrainConfig::default()
        };
        let mut trainer = Trainer::new(&arch, Bridge::preset(Method::Fm), layout, None, cfg)?;
        let (x, _, tasks) = random_inputs(64, layout.width(), layout.dof, 2);
        let data: Vec<Vec<f32>> = (0..64)
            .map(|i| (0..layout.width()).map(|k| x[(i, k)]).collect())
            .collect();
        let mut source = MemorySource::new(MotionBatch::from_rows(layout, &data)?, tasks)?;
        let case = Case {
            name: "train_fm_b32".into(),
            what: "FM training step, B = 32, L = 256 (forward + backward + clip + Adam + EMA)"
                .into(),
            // backward ≈ 2 × forward (input and weight gradients)
            gflop: 3.0 * gflop(unet.macs(b, layout.len)),
            reps: slow_reps,
            ours: Box::new(move || {
                trainer.step(&mut source)?;
                Ok(())
            }),
        };
        results.push(measure(&mut w, case)?);
    }
    let load_end = loadavg();
    drop(w);

    // 6. report
    let mut out = BTreeMap::new();
    println!(
        "\n{threads} threads; f32 matmul peak ours {peak:.0} GFLOP/s, torch {torch_peak:.0}; load average {load_start} → {load_end}\n"
    );
    println!(
        "| case | GFLOP/call | ours median (p25–p75) | torch median (p25–p75) | torch/ours | ours % peak | torch % peak |"
    );
    println!("|---|---|---|---|---|---|---|");
    let ms = |s: &Stats| {
        format!(
            "{:.2} ms ({:.2}–{:.2})",
            s.median * 1e3,
            s.p25 * 1e3,
            s.p75 * 1e3
        )
    };
    let mut meta_cases = serde_json::Map::new();
    for m in &results {
        let ratio = m.torch.median / m.ours.median;
        println!(
            "| {} | {:.3} | {} | {} | {:.2} | {:.1} % | {:.1} % |",
            m.name,
            m.gflop,
            ms(&m.ours),
            ms(&m.torch),
            ratio,
            100.0 * m.gflop / m.ours.median / peak,
            100.0 * m.gflop / m.torch.median / peak
        );
        out.insert(
            m.name.clone(),
            json!({"ours_s": m.ours.median, "torch_s": m.torch.median, "ratio": ratio,
                   "gflops": m.gflop, "peak_gflops": peak}),
        );
        meta_cases.insert(
            m.name.clone(),
            json!({"what": m.what, "ours": m.ours.json(), "torch": m.torch.json()}),
        );
    }
    vs_expert_cases(&args.only, &mut out)?;
    let path = out_dir.join("bench.json");
    write_atomic(&path, &serde_json::to_string_pretty(&out)?)?;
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
        &serde_json::to_string_pretty(&meta)?,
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
        let v = crate::vs_expert::measure(bench, 0)?;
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
