//! Seeded mutations of real inputs fed to the project's loaders (`cargo xtask fuzz`).
//!
//! Targets: `weights` (`Model::from_bytes`, then the recorded limits and a projector of the
//! recorded layout, as a planner would), `checkpoint` (`Trainer::resume`), `urdf`
//! (`Chain::from_urdf_str`), `dataset` (`Dataset::from_bytes`), `plan` (`PlanFile::parse` and
//! its normalised motions and task, as `plot plan` reads them) and `mat`
//! (`lasa::parse_mat`). The real inputs: the shipped weights and a small model saved with
//! checksums, a checkpoint of a two-step training run, the Gen3 URDF, a dataset converted by
//! the data crate from synthetic LASA-layout demonstrations, a plan JSON of that layout, and
//! MAT-5 files in LASA's layout (compressed and not; the real LASA data is never committed).
//!
//! Input `i` of a target is a deterministic function of `(target, seed, i)`: one to four
//! mutations (bit flips, byte sets, truncation, insertion, deletion, chunk duplication, number
//! swaps in the JSON text of a file) of one of the target's real inputs, half of the byte
//! positions drawn inside a safetensors file's JSON header. Each input runs under
//! `catch_unwind`. [`CappedAlloc`], installed as a binary's global allocator, refuses any single
//! allocation over [`ALLOC_CAP`] (1 GiB) while [`CAP_ON`] is set, so a worker process can
//! report a loader that asks for too much instead of being killed by the system.

use std::alloc::{GlobalAlloc, Layout, System};
use std::io::{BufRead, Write};
use std::panic::AssertUnwindSafe;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{bail, create_dir_all, BenchError, OptionExt, Result, ResultExt};

/// Largest single allocation a fuzzed loader may make.
pub const ALLOC_CAP: usize = 1 << 30;

/// Whether [`CappedAlloc`] refuses allocations over [`ALLOC_CAP`] (set while a worker fuzzes).
pub static CAP_ON: AtomicBool = AtomicBool::new(false);
/// The input a worker is running (`u64::MAX`: none), for the refusal message and the watchdog.
pub static CURRENT: AtomicU64 = AtomicU64::new(u64::MAX);
/// When the current input started, milliseconds since the worker's epoch.
pub static STARTED_MS: AtomicU64 = AtomicU64::new(0);

/// The system allocator that, while a worker fuzzes, refuses (returns null for) any single
/// allocation over [`ALLOC_CAP`] and says so on stderr first; otherwise it is `System`.
pub struct CappedAlloc;

// SAFETY: every call is forwarded to `System` unchanged, or answered with null, which the
// `GlobalAlloc` contract allows for any request.
unsafe impl GlobalAlloc for CappedAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if refuse(layout.size()) {
            return std::ptr::null_mut();
        }
        // SAFETY: forwarded with the caller's layout.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if refuse(layout.size()) {
            return std::ptr::null_mut();
        }
        // SAFETY: forwarded with the caller's layout.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if refuse(new_size) {
            return std::ptr::null_mut();
        }
        // SAFETY: forwarded with the caller's arguments.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Whether to refuse an allocation of `size` bytes; on refusal writes `OVERCAP <input> <size>`
/// to stderr without allocating.
fn refuse(size: usize) -> bool {
    if size <= ALLOC_CAP || !CAP_ON.load(Ordering::Relaxed) {
        return false;
    }
    let mut buf = [0u8; 64];
    let mut n = 0;
    let mut put = |b: &[u8]| {
        for &c in b {
            if n < buf.len() {
                buf[n] = c;
                n += 1;
            }
        }
    };
    put(b"\nOVERCAP ");
    put_u64(&mut put, CURRENT.load(Ordering::Relaxed));
    put(b" ");
    put_u64(&mut put, size as u64);
    put(b"\n");
    let _ = std::io::stderr().write_all(&buf[..n]);
    true
}

/// Writes the decimal digits of `v` through `put`, from a stack buffer (no allocation).
fn put_u64(put: &mut impl FnMut(&[u8]), mut v: u64) {
    let mut tmp = [0u8; 20];
    let mut i = tmp.len();
    loop {
        i -= 1;
        tmp[i] = b'0' + (v % 10) as u8;
        v /= 10;
        if v == 0 {
            break;
        }
    }
    put(&tmp[i..]);
}

/// The loaders.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Target {
    /// Weights files (`Model::from_bytes`).
    Weights,
    /// Training checkpoints (`Trainer::resume`).
    Checkpoint,
    /// URDF text (`Chain::from_urdf_str`).
    Urdf,
    /// Dataset files (`Dataset::from_bytes`).
    Dataset,
    /// Plan JSON (`PlanFile::parse`).
    Plan,
    /// LASA MAT-5 files (`lasa::parse_mat`).
    Mat,
}

impl Target {
    /// Every target, in report order.
    pub const ALL: [Target; 6] = [
        Target::Weights,
        Target::Checkpoint,
        Target::Urdf,
        Target::Dataset,
        Target::Plan,
        Target::Mat,
    ];

    /// The loader a target feeds, in words.
    pub fn loader(self) -> &'static str {
        match self {
            Target::Weights => "Weights files (`Model::from_bytes`)",
            Target::Checkpoint => "Training checkpoints (`Trainer::resume`)",
            Target::Urdf => "URDF text (`Chain::from_urdf_str`)",
            Target::Dataset => "Dataset files (`Dataset::from_bytes`)",
            Target::Plan => "Plan JSON (`PlanFile::parse`)",
            Target::Mat => "LASA MAT-5 files (`lasa::parse_mat`)",
        }
    }

    /// The target's name on the command line.
    pub fn key(self) -> &'static str {
        match self {
            Target::Weights => "weights",
            Target::Checkpoint => "checkpoint",
            Target::Urdf => "urdf",
            Target::Dataset => "dataset",
            Target::Plan => "plan",
            Target::Mat => "mat",
        }
    }
}

/// What one input did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// The loader accepted it.
    Ok,
    /// The loader returned an error.
    Error,
    /// The loader panicked.
    Panic,
}

/// Counts of one target.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Counts {
    /// Inputs run.
    pub inputs: u64,
    /// Accepted.
    pub ok: u64,
    /// Typed errors.
    pub errors: u64,
    /// Panics.
    pub panics: u64,
    /// Inputs over the time limit.
    pub timeouts: u64,
    /// Inputs that asked for one allocation over the cap.
    pub over_cap: u64,
    /// Workers that ended otherwise (neither timeout nor refused allocation).
    pub crashes: u64,
    /// The first few panic messages, with their input index.
    pub panic_messages: Vec<String>,
    /// Wall time, seconds.
    pub seconds: f64,
}

impl Counts {
    /// Counts input `i`'s outcome (and keeps the first few panic messages).
    pub fn add(&mut self, i: u64, o: Outcome, msg: Option<String>) {
        self.inputs += 1;
        match o {
            Outcome::Ok => self.ok += 1,
            Outcome::Error => self.errors += 1,
            Outcome::Panic => {
                self.panics += 1;
                if self.panic_messages.len() < 10 {
                    self.panic_messages
                        .push(format!("input {i}: {}", msg.unwrap_or_default()));
                }
            }
        }
    }
}

/// A target's real inputs and a scratch directory.
pub struct Corpus {
    target: Target,
    inputs: Vec<Vec<u8>>,
    dir: PathBuf,
}

impl Drop for Corpus {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
        // The process's folder goes too once its last corpus is gone (it fails while another
        // corpus of the same target, in another test thread, still uses it).
        if let Some(parent) = self.dir.parent() {
            let _ = std::fs::remove_dir(parent);
        }
    }
}

/// Distinguishes the corpora of one target that one process builds (tests run in threads).
static CORPUS_SERIAL: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

fn synthetic_shapes() -> Vec<xflowmp_data::lasa::LasaShape> {
    use xflowmp_data::lasa::{LasaDemo, LasaShape};
    (0..2)
        .map(|s| LasaShape {
            name: format!("S{s}"),
            demos: (0..7)
                .map(|i| LasaDemo {
                    pos: (0..16)
                        .map(|k| {
                            let u = 1.0 - k as f64 / 15.0;
                            let a = 3.0 * u + s as f64 + 0.3 * i as f64;
                            [-40.0 * u * a.cos(), 30.0 * u * a.sin()]
                        })
                        .collect(),
                    dt: 0.01,
                })
                .collect(),
        })
        .collect()
}

impl Corpus {
    /// The real inputs of `target`.
    pub fn new(target: Target) -> Result<Self> {
        let serial = CORPUS_SERIAL.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let dir = std::env::temp_dir()
            .join(format!(
                "xflowmp-fuzz-{}-{}",
                target.key(),
                std::process::id()
            ))
            .join(serial.to_string());
        create_dir_all(&dir)?;
        let root = crate::benchmark::workspace_root();
        let inputs = match target {
            Target::Weights => {
                let tiny = dir.join("tiny.safetensors");
                tiny_trainer()?.model().save(&tiny)?;
                vec![
                    std::fs::read(root.join("fixtures/weights/rpm-xflowmp.safetensors"))?,
                    std::fs::read(&tiny)?,
                ]
            }
            Target::Checkpoint => {
                let ckpt = dir.join("base.ckpt.safetensors");
                let mut t = tiny_trainer()?;
                t.train_until(&mut tiny_source()?, 2, Some(&ckpt))?;
                vec![std::fs::read(&ckpt)?]
            }
            Target::Urdf => vec![xflowmp_kinova::GEN3_URDF.as_bytes().to_vec()],
            Target::Dataset => {
                let ds = xflowmp_data::lasa::lasa_dataset(
                    &synthetic_shapes(),
                    &xflowmp_data::lasa::LasaConfig::default(),
                )?;
                vec![ds.to_bytes()?]
            }
            Target::Plan => vec![plan_json()?.into_bytes()],
            Target::Mat => {
                let s = &synthetic_shapes()[0];
                vec![
                    xflowmp_data::lasa::encode_mat(s, true),
                    xflowmp_data::lasa::encode_mat(s, false),
                ]
            }
        };
        Ok(Self {
            target,
            inputs,
            dir,
        })
    }

    /// Mutated input `i` under `seed`.
    pub fn input(&self, seed: u64, i: u64) -> Vec<u8> {
        let tag = Target::ALL
            .iter()
            .position(|t| *t == self.target)
            .unwrap_or(0) as u64;
        let mut rng =
            ChaCha8Rng::seed_from_u64(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ (tag << 56) ^ i);
        let base = &self.inputs[rng.gen_range(0..self.inputs.len())];
        let mut b = base.clone();
        let header = safetensors_header_len(base);
        for _ in 0..rng.gen_range(1..=4) {
            mutate(&mut rng, &mut b, header);
        }
        b
    }

    /// Runs the target's loader on `bytes`.
    pub fn run(&self, bytes: &[u8]) -> Result<()> {
        match self.target {
            Target::Weights => {
                let m = xflowmp_nets::Model::from_bytes(bytes)?;
                let limits = match m.info.get(xflowmp::LIMITS_INFO_KEY) {
                    Some(j) => serde_json::from_str::<xflowmp_limits::Limits>(j)?,
                    None => xflowmp_limits::Limits::uniform(m.layout.dof, -1.0, 1.0, 5.0, 50.0)?,
                };
                limits.validate()?;
                xflowmp_limits::Projector::new(m.layout, limits)?;
                let _ = m.fast();
            }
            Target::Checkpoint => {
                let p = self.dir.join("fuzzed.ckpt.safetensors");
                std::fs::write(&p, bytes)?;
                xflowmp_nets::Trainer::resume(&p)?;
            }
            Target::Urdf => {
                xflowmp_kinova::Chain::from_urdf_str(&String::from_utf8_lossy(bytes))?;
            }
            Target::Dataset => {
                xflowmp_data::Dataset::from_bytes(bytes)?;
            }
            Target::Plan => {
                let plan = crate::plots::PlanFile::parse(&String::from_utf8_lossy(bytes))?;
                plan.layout()?;
                plan.task()?;
                plan.normalised(&plan.motions)?;
                plan.normalised(&plan.raw_motions)?;
            }
            Target::Mat => {
                xflowmp_data::lasa::parse_mat("fuzz", bytes)?;
            }
        }
        Ok(())
    }
}

fn tiny_source() -> Result<xflowmp_nets::MemorySource> {
    let ds = xflowmp_data::lasa::lasa_dataset(
        &synthetic_shapes(),
        &xflowmp_data::lasa::LasaConfig::default(),
    )?;
    let (motions, tasks, _) = ds.train_batch();
    Ok(xflowmp_nets::MemorySource::new(motions, tasks)?)
}

fn tiny_trainer() -> Result<xflowmp_nets::Trainer> {
    use xflowmp_nets::{ArchPreset, TrainConfig, Trainer, UNetConfig};
    let ds = xflowmp_data::lasa::lasa_dataset(
        &synthetic_shapes(),
        &xflowmp_data::lasa::LasaConfig::default(),
    )?;
    let layout = ds.meta.layout;
    let arch = UNetConfig::preset(ArchPreset::Tiny, layout, 2);
    let cfg = TrainConfig {
        batch_size: 4,
        seed: 1,
        progress: false,
        checkpoint_every: 0,
        ..TrainConfig::default()
    };
    Ok(Trainer::new(
        &arch,
        xflowmp_bridge::Bridge::preset(xflowmp_bridge::Method::XFlowMp),
        layout,
        Some(ds.meta.normaliser.clone()),
        cfg,
    )?)
}

/// A plan file of 2 samples of a 8 × 2 motion, as `sample --out` writes one.
fn plan_json() -> Result<String> {
    let (len, dof) = (8usize, 2usize);
    let motion: Vec<f32> = (0..len * 3 * dof)
        .map(|k| (k as f32 * 0.37).sin())
        .collect();
    let v = serde_json::json!({
        "bench": "rpm",
        "method": "xflowmp",
        "len": len,
        "dof": dof,
        "start": [-0.7, 0.131],
        "goal": [0.7, -0.2],
        "normaliser": {"center": [0.0, 0.0], "radius": [1.0, 1.0], "duration": 5.0},
        "motions": [motion, motion],
        "projected_motions": [motion, motion],
        "raw_motions": [motion, motion],
        "feasible": [true, false],
    });
    Ok(serde_json::to_string_pretty(&v)?)
}

/// Length `8 + n` of a safetensors file's length prefix and JSON header, when `b` is one.
fn safetensors_header_len(b: &[u8]) -> Option<usize> {
    let n = u64::from_le_bytes(b.get(..8)?.try_into().ok()?) as usize;
    (n > 0 && n.checked_add(8)? <= b.len() && b.get(8) == Some(&b'{')).then_some(8 + n)
}

const NUMBERS: [&str; 16] = [
    "0",
    "-1",
    "1",
    "-5",
    "2",
    "1e12",
    "1000000000000",
    "4294967296",
    "18446744073709551615",
    "1e308",
    "1e999",
    "-1e30",
    "0.0",
    "1e-320",
    "65537",
    "9223372036854775807",
];

/// One seeded mutation of `b`; with a safetensors header of `header` bytes, half the
/// positions fall inside it.
fn mutate(rng: &mut ChaCha8Rng, b: &mut Vec<u8>, header: Option<usize>) {
    if b.is_empty() {
        b.push(rng.gen());
        return;
    }
    let pos = |rng: &mut ChaCha8Rng, len: usize| -> usize {
        match header {
            Some(h) if rng.gen_bool(0.5) => rng.gen_range(0..h.min(len).max(1)),
            _ => rng.gen_range(0..len),
        }
    };
    match rng.gen_range(0..8) {
        0 => {
            let i = pos(rng, b.len());
            b[i] ^= 1 << rng.gen_range(0..8);
        }
        1 => {
            let i = pos(rng, b.len());
            b[i] = rng.gen();
        }
        2 => {
            let n = rng.gen_range(0..b.len());
            b.truncate(n);
        }
        3 => {
            let i = pos(rng, b.len());
            let n = rng.gen_range(1..=16);
            let ins: Vec<u8> = (0..n).map(|_| rng.gen()).collect();
            b.splice(i..i, ins);
        }
        4 => {
            let i = pos(rng, b.len());
            let n = rng.gen_range(1..=64).min(b.len() - i);
            b.drain(i..i + n);
        }
        5 => {
            let i = pos(rng, b.len());
            let n = rng.gen_range(1..=256).min(b.len() - i);
            let chunk = b[i..i + n].to_vec();
            let j = pos(rng, b.len());
            b.splice(j..j, chunk);
        }
        _ => {
            // A number in the text (a JSON file, or a safetensors header) swapped for another.
            let end = header.unwrap_or(b.len()).min(b.len());
            let starts: Vec<usize> = (0..end)
                .filter(|&k| {
                    (b[k].is_ascii_digit() || b[k] == b'-')
                        && (k == 0 || !(b[k - 1].is_ascii_digit() || b[k - 1] == b'.'))
                })
                .collect();
            if starts.is_empty() {
                let i = pos(rng, b.len());
                b[i] ^= 0x20;
                return;
            }
            let s = starts[rng.gen_range(0..starts.len())];
            let mut e = s + 1;
            while e < b.len() && matches!(b[e], b'0'..=b'9' | b'.' | b'e' | b'E' | b'+' | b'-') {
                e += 1;
            }
            let new = NUMBERS[rng.gen_range(0..NUMBERS.len())].as_bytes();
            let delta = new.len() as i64 - (e - s) as i64;
            b.splice(s..e, new.iter().copied());
            // Keep a safetensors header's length prefix consistent, so the header is parsed.
            if let Some(h) = header {
                if e <= h && b.len() >= 8 {
                    let n = (h as i64 - 8 + delta).max(0) as u64;
                    b[..8].copy_from_slice(&n.to_le_bytes());
                }
            }
        }
    }
}

/// Runs one input under `catch_unwind`.
pub fn run_one(corpus: &Corpus, bytes: &[u8]) -> (Outcome, Option<String>) {
    match std::panic::catch_unwind(AssertUnwindSafe(|| corpus.run(bytes))) {
        Ok(Ok(())) => (Outcome::Ok, None),
        Ok(Err(_)) => (Outcome::Error, None),
        Err(p) => {
            let msg = p
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| p.downcast_ref::<String>().cloned());
            (Outcome::Panic, msg)
        }
    }
}

/// Inputs `[from, to)` of `target` in this process (no watchdog, no subprocess: a hang or a
/// refused allocation ends the caller). Inputs slower than `timeout` count as timeouts.
pub fn fuzz_in_process(
    target: Target,
    seed: u64,
    from: u64,
    to: u64,
    timeout: Duration,
) -> Result<Counts> {
    let corpus = Corpus::new(target)?;
    let t0 = Instant::now();
    let mut c = Counts::default();
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    for i in from..to {
        let bytes = corpus.input(seed, i);
        let t = Instant::now();
        let (o, msg) = run_one(&corpus, &bytes);
        c.add(i, o, msg);
        if t.elapsed() > timeout {
            c.timeouts += 1;
        }
    }
    std::panic::set_hook(hook);
    c.seconds = t0.elapsed().as_secs_f64();
    Ok(c)
}

/// The worker's side of [`supervise`]: runs inputs `from..inputs` of `target` under `seed`
/// with the allocation cap on, one line per input on stdout (`{i} ok`, `{i} err`,
/// `{i} panic {message}`), then `done`. A watchdog thread writes `{i} timeout` and ends the
/// process (exit code 3) when an input runs longer than `timeout_s` seconds.
pub fn worker(target: Target, seed: u64, from: u64, inputs: u64, timeout_s: f64) -> Result<()> {
    let corpus = Corpus::new(target)?;
    std::panic::set_hook(Box::new(|_| {}));
    let timeout_ms = (timeout_s * 1000.0) as u64;
    let epoch = Instant::now();
    std::thread::spawn(move || loop {
        std::thread::sleep(Duration::from_millis(50));
        let i = CURRENT.load(Ordering::SeqCst);
        let started = STARTED_MS.load(Ordering::SeqCst);
        let now = epoch.elapsed().as_millis() as u64;
        if i != u64::MAX
            && now.saturating_sub(started) > timeout_ms
            && CURRENT.load(Ordering::SeqCst) == i
        {
            let mut out = std::io::stdout().lock();
            let _ = writeln!(out, "{i} timeout");
            let _ = out.flush();
            std::process::exit(3);
        }
    });
    let mut out = std::io::BufWriter::new(std::io::stdout());
    for i in from..inputs {
        let bytes = corpus.input(seed, i);
        STARTED_MS.store(epoch.elapsed().as_millis() as u64, Ordering::SeqCst);
        CURRENT.store(i, Ordering::SeqCst);
        CAP_ON.store(true, Ordering::SeqCst);
        let (o, msg) = run_one(&corpus, &bytes);
        CAP_ON.store(false, Ordering::SeqCst);
        CURRENT.store(u64::MAX, Ordering::SeqCst);
        let word = match o {
            Outcome::Ok => "ok",
            Outcome::Error => "err",
            Outcome::Panic => "panic",
        };
        let msg = msg.unwrap_or_default().replace('\n', " ");
        writeln!(out, "{i} {word} {msg}")?;
        // Flushed per input, so the parent knows exactly where a dying worker was.
        out.flush()?;
    }
    writeln!(out, "done")?;
    out.flush()?;
    Ok(())
}

/// Runs `inputs` inputs of `target` under `seed` in worker processes, each started by
/// `command(from)` (a command that runs [`worker`] on inputs `from..inputs` with the time
/// limit `timeout_s`), and counts what each input did: a worker that reports a timeout, or
/// dies (a refused allocation, `OVERCAP` on its stderr, or a crash) in an input, is replaced by
/// a new one at the next input.
pub fn supervise(
    target: Target,
    inputs: u64,
    timeout_s: f64,
    mut command: impl FnMut(u64) -> std::process::Command,
) -> Result<Counts> {
    let t0 = Instant::now();
    let mut c = Counts::default();
    let mut next = 0u64;
    let err_path = std::env::temp_dir().join(format!("xflowmp-fuzz-stderr-{}", std::process::id()));
    while next < inputs {
        let err_file = std::fs::File::create(&err_path)?;
        let mut child = command(next)
            .stdout(std::process::Stdio::piped())
            .stderr(err_file)
            .spawn()
            .context("starting a fuzz worker")?;
        let stdout = child.stdout.take().or_missing("worker stdout")?;
        let mut done = false;
        let mut timed_out = None;
        let mut last = None;
        for line in std::io::BufReader::new(stdout).lines() {
            let line = line?;
            if line == "done" {
                done = true;
                break;
            }
            let mut parts = line.splitn(3, ' ');
            let i: u64 = parts
                .next()
                .unwrap_or("")
                .parse()
                .map_err(|_| BenchError::Invalid(format!("worker output {line:?}")))?;
            match parts.next().unwrap_or("") {
                "ok" => c.add(i, Outcome::Ok, None),
                "err" => c.add(i, Outcome::Error, None),
                "panic" => c.add(i, Outcome::Panic, parts.next().map(String::from)),
                "timeout" => timed_out = Some(i),
                other => bail!("worker said {other:?}"),
            }
            last = Some(i);
        }
        let pid = child.id();
        child.wait()?;
        // A worker that died did not remove its scratch directory.
        let _ = std::fs::remove_dir_all(
            std::env::temp_dir().join(format!("xflowmp-fuzz-{}-{pid}", target.key())),
        );
        if done {
            break;
        }
        if let Some(i) = timed_out {
            c.inputs += 1;
            c.timeouts += 1;
            if c.panic_messages.len() < 10 {
                c.panic_messages
                    .push(format!("input {i}: over the time limit of {} s", timeout_s));
            }
            next = i + 1;
            continue;
        }
        // The worker died in the input after the last one it reported.
        let i = last.map_or(next, |l| l + 1);
        let stderr = std::fs::read_to_string(&err_path).unwrap_or_default();
        c.inputs += 1;
        let marker = format!("OVERCAP {i} ");
        if let Some(line) = stderr.lines().find(|l| l.starts_with(&marker)) {
            c.over_cap += 1;
            if c.panic_messages.len() < 10 {
                let size = line.trim_start_matches(&marker);
                c.panic_messages
                    .push(format!("input {i}: one allocation of {size} bytes refused"));
            }
        } else {
            c.crashes += 1;
            if c.panic_messages.len() < 10 {
                let tail: String = stderr
                    .lines()
                    .filter(|l| {
                        l.contains("Error")
                            || l.contains("panicked")
                            || l.contains("memory allocation")
                            || l.contains("overflow")
                    })
                    .take(3)
                    .collect::<Vec<_>>()
                    .join(" | ");
                c.panic_messages
                    .push(format!("input {i}: worker died: {tail}"));
            }
        }
        next = i + 1;
    }
    let _ = std::fs::remove_file(&err_path);
    c.seconds = t0.elapsed().as_secs_f64();
    Ok(c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[global_allocator]
    static GLOBAL: CappedAlloc = CappedAlloc;

    /// A short run of every loader: no panic, no input over the time limit. (The allocation
    /// cap and the watchdog need the worker processes of `cargo xtask fuzz`; here an input
    /// over the cap would end the test process, which fails it too.)
    #[test]
    fn every_loader_survives_a_short_run() {
        for t in Target::ALL {
            let n = match t {
                Target::Weights => 40,
                Target::Checkpoint => 100,
                _ => 300,
            };
            CAP_ON.store(true, Ordering::SeqCst);
            let c = fuzz_in_process(t, 7, 0, n, Duration::from_secs(20)).unwrap();
            CAP_ON.store(false, Ordering::SeqCst);
            assert_eq!(c.inputs, n, "{t:?}");
            assert_eq!(c.panics, 0, "{t:?}: {:?}", c.panic_messages);
            assert_eq!(c.timeouts, 0, "{t:?}");
            assert!(
                c.errors > 0,
                "{t:?}: the mutations reach the loader's checks"
            );
        }
    }

    #[test]
    fn inputs_are_a_function_of_target_seed_and_index() {
        let c = Corpus::new(Target::Plan).unwrap();
        assert_eq!(c.input(3, 17), c.input(3, 17));
        assert_ne!(c.input(3, 17), c.input(4, 17));
        // The unmutated inputs load.
        for b in &c.inputs {
            c.run(b).unwrap();
        }
        for t in [
            Target::Mat,
            Target::Dataset,
            Target::Urdf,
            Target::Checkpoint,
            Target::Weights,
        ] {
            let c = Corpus::new(t).unwrap();
            for b in &c.inputs {
                c.run(b).unwrap_or_else(|e| panic!("{t:?}: {e:#}"));
            }
        }
    }
}
