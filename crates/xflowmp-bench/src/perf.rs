//! The pieces of the comparison with a PyTorch re-implementation of the U-Net on the same
//! weights: the torch worker process (`bench/torch_bench.py`, one JSON command a line), its
//! Python environment, the cross-check of one network on the same inputs, timed cases run
//! alternately (ours, torch), our matmul peak, and the machine's load.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::time::{Duration, Instant};

use faer::Mat;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde_json::{json, Value};
use xflowmp::{Planner, SamplerSettings};
use xflowmp_bridge::{Bridge, Method};
use xflowmp_integrate::SolverConfig;
use xflowmp_motion::{ChannelScale, MotionBatch, MotionLayout, MotionSpace, Task};
use xflowmp_nets::kernels::matmul::{matmul, View};
use xflowmp_nets::kernels::Par;
use xflowmp_nets::{FastNet, MemorySource, Model, Network, TrainConfig, Trainer, UNetConfig};

use crate::benchmark::Bench;
use crate::error::{bail, ensure, BenchError, OptionExt, Result, ResultExt};

/// Largest relative error `‖ours − torch‖/‖torch‖` the cross-check accepts.
pub const MAX_REL_ERR: f64 = 1e-4;
/// Pause between two measurements, so that spinning worker threads of one side (rayon,
/// OpenMP) have gone to sleep before the other side starts.
pub const PAUSE: Duration = Duration::from_millis(30);

/// Order statistics of one side's timings.
#[derive(Debug, Clone, Copy)]
pub struct Timings {
    /// Median.
    pub median: f64,
    /// First quartile.
    pub p25: f64,
    /// Third quartile.
    pub p75: f64,
    /// Fastest.
    pub min: f64,
    /// Slowest.
    pub max: f64,
}

impl Timings {
    /// The order statistics of `v` (linear interpolation between order statistics); `None`
    /// when `v` is empty.
    pub fn of(v: &[f64]) -> Option<Self> {
        if v.is_empty() {
            return None;
        }
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        let q = |p: f64| {
            let x = p * (s.len() - 1) as f64;
            let (i, f) = (x.floor() as usize, x - x.floor());
            let j = (i + 1).min(s.len() - 1);
            s[i] * (1.0 - f) + s[j] * f
        };
        Some(Self {
            median: q(0.5),
            p25: q(0.25),
            p75: q(0.75),
            min: s[0],
            max: s[s.len() - 1],
        })
    }
    /// The statistics as a JSON object.
    pub fn json(&self) -> Value {
        json!({"median": self.median, "p25": self.p25, "p75": self.p75,
               "min": self.min, "max": self.max})
    }
}

/// The torch worker process.
pub struct Worker {
    child: Child,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
}

impl Worker {
    /// Starts `bench_dir/torch_bench.py` under `python` with `threads` OpenMP/MKL threads.
    pub fn start(python: &Path, bench_dir: &Path, threads: usize) -> Result<Self> {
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
        let stdin = child.stdin.take().or_missing("worker stdin")?;
        let stdout = BufReader::new(child.stdout.take().or_missing("worker stdout")?);
        Ok(Self {
            child,
            stdin,
            stdout,
        })
    }

    /// Sends one command and returns its answer; an `error` answer becomes an error.
    pub fn call(&mut self, req: Value) -> Result<Value> {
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

    /// Sends one command and returns the number `key` of its answer.
    pub fn num(&mut self, req: Value, key: &str) -> Result<f64> {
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
pub fn python(root: &Path, given: Option<PathBuf>) -> Result<PathBuf> {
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

/// The system's load averages over 1, 5 and 15 minutes (`/proc/loadavg`; "unknown" elsewhere).
pub fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "unknown".into())
}

/// Fraction of the machine's CPU time spent busy over `dt` (from `/proc/stat`), before the
/// benchmark starts: what other processes are using.
pub fn busy_fraction(dt: Duration) -> Option<f64> {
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

/// Our f32 matmul rate, `n³` with the gemm crate on the rayon pool (the nets' own entry
/// point): median of `reps` calls, in GFLOP/s.
pub fn our_peak(n: usize, reps: usize) -> f64 {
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
    Timings::of(&t).map_or(f64::NAN, |s| 2.0 * (n as f64).powi(3) / s.median / 1e9)
}

/// Random rows `b × width` and tasks of dimension `2d`, seeded.
pub fn random_inputs(
    b: usize,
    width: usize,
    dof: usize,
    seed: u64,
) -> (Mat<f32>, Vec<f32>, Vec<Task>) {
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
pub fn write_tensors(path: &Path, t: &[(&str, Vec<usize>, &[f32])]) -> Result<()> {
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
                .map_err(|e| BenchError::Invalid(format!("tensor {n}: {e}")))
        })
        .collect::<Result<Vec<_>>>()?;
    safetensors::serialize_to_file(views, &None, path)
        .map_err(|e| BenchError::Invalid(format!("writing {}: {e}", path.display())))
}

/// One cross-check: our FastNet against torch on the same inputs.
pub fn cross_check(
    w: &mut Worker,
    net: &Network<f32>,
    weights: &Path,
    prefix: &str,
    layout: MotionLayout,
    b: usize,
    dir: &Path,
) -> Result<f64> {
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
pub struct Case<'a> {
    /// The case's name (the torch worker's case of the same name).
    pub name: String,
    /// What the case measures, in words.
    pub what: String,
    /// Dense GFLOP of one call.
    pub gflop: f64,
    /// Timed pairs.
    pub reps: usize,
    /// Our side, one call.
    pub ours: Box<dyn FnMut() -> Result<()> + 'a>,
}

/// A measured case: both sides' timings, seconds.
pub struct Measured {
    /// The case's name.
    pub name: String,
    /// What the case measures.
    pub what: String,
    /// Dense GFLOP of one call.
    pub gflop: f64,
    /// Our timings.
    pub ours: Timings,
    /// Torch's timings.
    pub torch: Timings,
}

/// Alternates ours and torch (A B A B …) `reps` times after one warm-up of ours (torch's
/// warm-up ran at setup).
pub fn measure(w: &mut Worker, mut c: Case<'_>) -> Result<Measured> {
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
        ours: Timings::of(&a).or_missing("no timed repetitions")?,
        torch: Timings::of(&b).or_missing("no timed repetitions")?,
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

/// Dense GFLOP of `macs` multiply-adds.
fn gflop(macs: usize) -> f64 {
    2.0 * macs as f64 / 1e9
}

/// A field network for L = 1000 (LASA's preset, random weights, seed 11) of `dof` degrees of
/// freedom, saved to `path` through our own writer for the torch side to read.
pub fn random_l1000_model(dof: usize, path: &Path) -> Result<Model> {
    let layout = MotionLayout::new(1000, dof)?;
    let cfg = UNetConfig::preset(Bench::Lasa.default_preset(), layout, 0);
    let model = Model {
        field: Network::new(&cfg, 11)?,
        score: None,
        bridge: Bridge::preset(Method::Fm),
        layout,
        space: MotionSpace::Grid,
        normaliser: None,
        channel_scale: ChannelScale::IDENTITY,
        info: Default::default(),
    };
    model.save(path)?;
    Ok(model)
}

/// The case `forward_l{len}_b{b}`: one forward of `net` (saved in `weights`) on `b` random
/// rows of `len` samples of `dof` coordinates, set up on the torch worker too.
pub fn forward_case<'a>(
    w: &mut Worker,
    net: &'a Network<f32>,
    weights: &Path,
    (len, dof, b): (usize, usize, usize),
    reps: usize,
) -> Result<Case<'a>> {
    let name = format!("forward_l{len}_b{b}");
    w.call(
        json!({"cmd": "setup", "case": name, "kind": "forward", "weights": weights,
                  "prefix": "field.", "batch": b, "len": len}),
    )?;
    let layout = MotionLayout::new(len, dof)?;
    let (x, s, tasks) = random_inputs(b, layout.width(), layout.dof, 1);
    let mut fast = FastNet::new(net);
    let mut out = Mat::<f32>::zeros(b, layout.width());
    Ok(Case {
        name,
        what: format!("field net forward, L = {len}, B = {b}"),
        gflop: gflop(net.unet().macs(b, len)),
        reps,
        ours: Box::new(move || {
            fast.forward(x.as_ref(), &s, &tasks, out.as_mut())?;
            Ok(())
        }),
    })
}

/// The case `plan_rpm_b{n}[_proj]`: one RobotPointMass task (−0.9, −0.9) → (0.9, 0.9), `n`
/// samples with the planner's default RK4 and probability flow, no repair, with (ours only)
/// or without the projection.
pub fn plan_case(
    w: &mut Worker,
    model: &Model,
    weights: &Path,
    n: usize,
    project: bool,
    reps: usize,
) -> Result<Case<'static>> {
    let name = format!("plan_rpm_b{n}{}", if project { "_proj" } else { "" });
    let normaliser = model
        .normaliser
        .clone()
        .or_missing("the shipped weights record no normaliser")?;
    let task = Task::new(
        normaliser.normalise_position(&[-0.9, -0.9])?,
        normaliser.normalise_position(&[0.9, 0.9])?,
    )?;
    let defaults = SamplerSettings::default();
    let steps = match defaults.solver {
        SolverConfig::Rk4 { steps } => steps,
        ref other => bail!("the planner's default solver is {other:?}, the torch loop is RK4"),
    };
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
    let mut seed = 0;
    Ok(Case {
        name,
        what: format!(
            "plan one RPM task, {n} samples, RK4 × {steps}, {}",
            if project {
                "ours with projection, torch without"
            } else {
                "no projection"
            }
        ),
        gflop: 4.0 * steps as f64 * gflop(model.field.unet().macs(n, model.layout.len)),
        reps,
        ours: Box::new(move || {
            seed += 1;
            planner.plan(&task, n, seed)?;
            Ok(())
        }),
    })
}

/// The case `train_fm_b{b}`: one flow-matching training step of the field net (forward,
/// backward, clip, Adam, EMA) at batch `b` on random motions of the model's layout.
pub fn train_case(
    w: &mut Worker,
    model: &Model,
    weights: &Path,
    b: usize,
    reps: usize,
) -> Result<Case<'static>> {
    let (name, layout) = (format!("train_fm_b{b}"), model.layout);
    w.call(json!({"cmd": "setup", "case": name, "kind": "train",
                  "weights": weights, "batch": b, "len": layout.len}))?;
    let cfg = TrainConfig {
        batch_size: b,
        progress: false,
        checkpoint_every: 0,
        ..TrainConfig::default()
    };
    let arch = model.field.config().clone();
    let mut trainer = Trainer::new(&arch, Bridge::preset(Method::Fm), layout, None, cfg)?;
    let (x, _, tasks) = random_inputs(64, layout.width(), layout.dof, 2);
    let data: Vec<Vec<f32>> = (0..64)
        .map(|i| (0..layout.width()).map(|k| x[(i, k)]).collect())
        .collect();
    let mut source = MemorySource::new(MotionBatch::from_rows(layout, &data)?, tasks)?;
    Ok(Case {
        name,
        what: format!(
            "FM training step, B = {b}, L = {} (forward + backward + clip + Adam + EMA)",
            layout.len
        ),
        // backward ≈ 2 × forward (input and weight gradients)
        gflop: 3.0 * gflop(model.field.unet().macs(b, layout.len)),
        reps,
        ours: Box::new(move || {
            trainer.step(&mut source)?;
            Ok(())
        }),
    })
}

/// The report of the measured cases against our matmul `peak` (GFLOP/s): the Markdown table
/// (case, GFLOP per call, both sides' medians with quartiles, the ratio torch/ours, each side's
/// share of the peak), `bench.json`'s entries and `bench-meta.json`'s cases.
pub fn report(
    results: &[Measured],
    peak: f64,
) -> (
    String,
    BTreeMap<String, Value>,
    serde_json::Map<String, Value>,
) {
    let mut table = String::from(
        "| case | GFLOP/call | ours median (p25–p75) | torch median (p25–p75) | torch/ours | ours % peak | torch % peak |\n|---|---|---|---|---|---|---|\n",
    );
    let ms = |s: &Timings| {
        format!(
            "{:.2} ms ({:.2}–{:.2})",
            s.median * 1e3,
            s.p25 * 1e3,
            s.p75 * 1e3
        )
    };
    let (mut out, mut cases) = (BTreeMap::new(), serde_json::Map::new());
    for m in results {
        let ratio = m.torch.median / m.ours.median;
        table += &format!(
            "| {} | {:.3} | {} | {} | {:.2} | {:.1} % | {:.1} % |\n",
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
        cases.insert(
            m.name.clone(),
            json!({"what": m.what, "ours": m.ours.json(), "torch": m.torch.json()}),
        );
    }
    (table, out, cases)
}
