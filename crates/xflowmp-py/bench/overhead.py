"""The cost of calling the planner from Python: wall time of `Planner.plan` against the time the
Rust planner measures for the same call (`plan.timing["total_s"]`). The difference is the
binding's overhead: reading the arguments, releasing and taking back the GIL, and turning the
three stages of motions, the verdicts and the timing into numpy arrays and dicts.

    python crates/xflowmp-py/bench/overhead.py [--repeats 30] [--n 25] [--weights W]

Prints the median and the spread over the repeats; the target is an overhead of at most 5 %
of the plan time. A benchmark, not a test: the numbers depend on the machine and its load.
"""

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

import xflowmp

ROOT = Path(__file__).resolve().parents[3]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--weights", default=str(ROOT / "fixtures/weights/rpm-xflowmp.safetensors"))
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--n", type=int, default=25)
    args = parser.parse_args()

    planner = xflowmp.Planner.from_weights(args.weights)
    start, goal = np.array([0.305, -0.142]), np.array([-0.700, 0.131])
    planner.plan(start, goal, n=args.n)  # warm-up: first-use allocations, page faults
    walls, inner = [], []
    for seed in range(args.repeats):
        t0 = time.perf_counter()
        plan = planner.plan(start, goal, n=args.n, seed=seed)
        walls.append(time.perf_counter() - t0)
        inner.append(plan.timing["total_s"])
    overhead = [w - r for w, r in zip(walls, inner)]
    share = [o / r for o, r in zip(overhead, inner)]
    ms = lambda xs: f"{1e3 * statistics.median(xs):.3f} ms"
    print(f"{planner.bench}: {args.repeats} plans of {args.n} motions ({planner.weights})")
    print(f"  plan (Rust, timing.total_s)  median {ms(inner)}")
    print(f"  call (Python, wall)          median {ms(walls)}")
    print(f"  overhead                     median {ms(overhead)}  max {1e3 * max(overhead):.3f} ms")
    print(f"  overhead / plan time         median {100 * statistics.median(share):.3f} %  "
          f"max {100 * max(share):.3f} %  (target ≤ 5 %)")


if __name__ == "__main__":
    main()
