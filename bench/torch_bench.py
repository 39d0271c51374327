"""The PyTorch side of `cargo xtask bench`: a worker that answers one JSON command a line.

The xtask starts this script once (`python bench/torch_bench.py`), sends a command on stdin and
reads one JSON answer line from stdout, so the two frameworks can be timed alternately in one run
(A B A B ...) without paying Python's start-up or torch's import for each measurement. Every
time reported is measured here, around the work alone, with `time.perf_counter`.

Commands (`cmd`):
  init    {threads}                     -> torch version and thread counts
  check   {weights, prefix, io}         -> relative error of torch's output against ours
  setup   {case, kind, ...}             -> prepares one case (kind: forward, plan, train)
  run     {case}                        -> seconds of one run of the case
  peak    {n, reps}                     -> torch's n^3 f32 matmul time (median) and GFLOP/s
  quit
"""

import json
import statistics
import sys
import time

import torch
from safetensors.torch import load_file

import torch_unet

# Flow-matching preset of crates/xflowmp-bridge (path.rs FM_SIGMA_MIN).
FM_SIGMA_MIN = 1e-4

CASES = {}


def answer(obj):
    sys.stdout.write(json.dumps(obj) + "\n")
    sys.stdout.flush()


def cmd_init(req):
    torch.set_num_threads(int(req["threads"]))
    # one inter-op thread: the benchmark runs one network call at a time, like ours
    try:
        torch.set_num_interop_threads(1)
    except RuntimeError:
        pass  # already set (only allowed once, before any parallel work)
    return {
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "interop_threads": torch.get_num_interop_threads(),
        "mkldnn": torch.backends.mkldnn.is_available(),
    }


def rel_err(a, b):
    """`||a - b|| / ||b||` in float64."""
    a, b = a.to(torch.float64), b.to(torch.float64)
    return float(torch.linalg.norm(a - b) / torch.linalg.norm(b))


def cmd_check(req):
    """`io` holds x (B, L*C), s (B), task (B, 2d) and ours (B, L*C): our FastNet's output."""
    net, _ = torch_unet.load(req["weights"], req["prefix"])
    io = load_file(req["io"])
    with torch.inference_mode():
        y = net(io["x"], io["s"], io["task"])
    return {"rel_err": rel_err(y, io["ours"]), "norm": float(torch.linalg.norm(io["ours"]))}


class Forward:
    """One network evaluation at batch B, horizon L, on fixed random inputs."""

    def __init__(self, req):
        self.net, _ = torch_unet.load(req["weights"], req.get("prefix", "field."))
        self.net.eval()
        cfg = self.net.cfg
        b, l = req["batch"], req["len"]
        g = torch.Generator().manual_seed(1)
        self.x = torch.randn(b, l * cfg["in_channels"], generator=g)
        self.s = torch.full((b,), 0.5)
        self.task = torch.rand(b, cfg["task_dim"], generator=g) * 2 - 1

    def run(self):
        with torch.inference_mode():
            self.net(self.x, self.s, self.task)


class Plan:
    """The planner's loop without projection: noise -> RK4 x steps of the probability-flow ODE
    dx/ds = v(x, s | task) over s_range -> start and goal written into the first and last
    position samples (crates/xflowmp/src/planner.rs, crates/xflowmp-integrate/src/fixed.rs)."""

    def __init__(self, req):
        self.net, meta = torch_unet.load(req["weights"], "field.")
        self.net.eval()
        layout = json.loads(meta["xflowmp.layout"])
        self.len, self.dof = layout["len"], layout["dof"]
        self.n, self.steps = req["n"], req["steps"]
        self.s0, self.s1 = req["s_range"]
        start = torch.tensor(req["start"], dtype=torch.float32)
        goal = torch.tensor(req["goal"], dtype=torch.float32)
        self.start, self.goal = start, goal
        self.task = torch.cat([start, goal])[None, :].repeat(self.n, 1)
        self.gen = torch.Generator().manual_seed(0)

    def field(self, s, x):
        return self.net(x, torch.full((self.n,), s), self.task)

    def run(self):
        w = self.len * 3 * self.dof
        with torch.inference_mode():
            x = torch.randn(self.n, w, generator=self.gen)
            h = (self.s1 - self.s0) / self.steps
            for i in range(self.steps):
                sa = self.s0 + i * h
                sm, sb = sa + 0.5 * h, sa + h
                k1 = self.field(sa, x)
                k2 = self.field(sm, x + 0.5 * h * k1)
                k3 = self.field(sm, x + 0.5 * h * k2)
                k4 = self.field(sb, x + h * k3)
                x = x + (h / 6.0) * (k1 + k4) + (h / 3.0) * (k2 + k3)
            # endpoints: position channel of sample 0 and L-1 (layout index l*3d + c*d + j)
            m = x.reshape(self.n, self.len, 3, self.dof)
            m[:, 0, 0, :] = self.start
            m[:, -1, 0, :] = self.goal
        return x


class Train:
    """One flow-matching training step at batch B, like `Trainer::step` with the FM preset:
    a minibatch of data motions and tasks, x0 ~ N(0, I), s ~ U(0, 1),
    x_s = (1 - (1 - sigma_min) s) x0 + s x1, u = x1 - (1 - sigma_min) x0,
    loss = mean (v(x_s, s | task) - u)^2, backward, global-norm clipping at 1, Adam
    (lr 2e-4, betas 0.9/0.999, eps 1e-8), and the EMA of the weights (decay 0.999)."""

    def __init__(self, req):
        self.net, meta = torch_unet.load(req["weights"], "field.")
        self.net.train()
        cfg = self.net.cfg
        self.b, self.len = req["batch"], req["len"]
        w = self.len * cfg["in_channels"]
        g = torch.Generator().manual_seed(2)
        self.data = torch.randn(64, w, generator=g)
        self.tasks = torch.rand(64, cfg["task_dim"], generator=g) * 2 - 1
        self.gen = g
        self.opt = torch.optim.Adam(self.net.parameters(), lr=2e-4, betas=(0.9, 0.999), eps=1e-8)
        self.params = list(self.net.parameters())
        self.ema = [p.detach().clone() for p in self.params]

    def run(self):
        idx = torch.randint(0, self.data.shape[0], (self.b,), generator=self.gen)
        x1, task = self.data[idx], self.tasks[idx]
        x0 = torch.randn(x1.shape, generator=self.gen)
        s = torch.rand(self.b, generator=self.gen)
        a = 1.0 - (1.0 - FM_SIGMA_MIN) * s[:, None]
        xs = a * x0 + s[:, None] * x1
        u = x1 - (1.0 - FM_SIGMA_MIN) * x0
        self.opt.zero_grad(set_to_none=True)
        loss = torch.mean((self.net(xs, s, task) - u) ** 2)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.params, 1.0)
        self.opt.step()
        with torch.no_grad():
            torch._foreach_lerp_(self.ema, self.params, 1.0 - 0.999)
        return loss.detach().item()


KINDS = {"forward": Forward, "plan": Plan, "train": Train}


def cmd_setup(req):
    CASES[req["case"]] = KINDS[req["kind"]](req)
    CASES[req["case"]].run()  # warm-up: first-call allocations and oneDNN primitive creation
    return {"ok": True}


def cmd_run(req):
    case = CASES[req["case"]]
    t0 = time.perf_counter()
    case.run()
    return {"s": time.perf_counter() - t0}


def cmd_peak(req):
    n, reps = int(req["n"]), int(req["reps"])
    g = torch.Generator().manual_seed(3)
    a = torch.randn(n, n, generator=g)
    b = torch.randn(n, n, generator=g)
    c = torch.empty(n, n)
    torch.mm(a, b, out=c)
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        torch.mm(a, b, out=c)
        times.append(time.perf_counter() - t0)
    med = statistics.median(times)
    return {"s": med, "gflops": 2.0 * n**3 / med / 1e9}


COMMANDS = {"init": cmd_init, "check": cmd_check, "setup": cmd_setup, "run": cmd_run, "peak": cmd_peak}


def main():
    for line in sys.stdin:
        line = line.strip()
        if not line:
            continue
        try:
            req = json.loads(line)
            if req.get("cmd") == "quit":
                answer({"ok": True})
                return
            answer(COMMANDS[req["cmd"]](req))
        except Exception as e:  # report every failure to the xtask, which stops the benchmark
            answer({"error": f"{type(e).__name__}: {e}"})


if __name__ == "__main__":
    main()
