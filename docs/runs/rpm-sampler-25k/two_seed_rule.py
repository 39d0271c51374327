"""Session 20: the sampler rule of `cargo xtask ablate` re-derived by hand, on one run's rows or
on the task-by-task means of several runs' rows (`ablate --compare` refuses rows of different
samplers, so there is no xtask form of this yet). Not used by any build, test or run.

    python3 two_seed_rule.py ablation-rpm-xflowmp.json [ablation-rpm-xflowmp-seed1.json]

Stages (xtask/src/ablate.rs `best_row`): drop rows whose mean TJ before repair is over 10x the
validation experts' (701.0 on RobotPointMass); all rows here are 100 % feasible, so the
feasibility stage keeps every row; then MMD after repair, MMD before repair (a row stays when its
paired t over tasks against the lowest is under 2.093, or its mean within 1 % of the lowest),
TJ and EC after repair (t only); then the fewest network passes, then the lowest MMD.
"""
import json, math, sys

T_CRIT, EXPERT_TJ = 2.093, 701.0
runs = [json.load(open(p)) for p in sys.argv[1:]]
mean = lambda v: sum(v) / len(v)
avg = lambda lists: [mean(col) for col in zip(*lists)]

def paired_t(a, b):
    d = [p - q for p, q in zip(a, b)]
    m = mean(d)
    sd = math.sqrt(sum((x - m) ** 2 for x in d) / (len(d) - 1))
    return m / (sd / math.sqrt(len(d))) if sd > 0 else 0.0

rows = []
for same in zip(*runs):
    assert len({r["label"] for r in same}) == 1
    rows.append({
        "label": same[0]["label"],
        "passes": same[0]["network_evals"],
        "tj_before": mean([r["without_repair"]["tj_mean"] for r in same]),
        "mmd": avg([r["per_task"]["mmd"] for r in same]),
        "mmd_before": avg([r["without_repair"]["per_task"]["mmd"] for r in same]),
        "tj": avg([r["per_task"]["tj_mean"] for r in same]),
        "ec": avg([r["per_task"]["ec_mean"] for r in same]),
    })
rows = [r for r in rows if r["tj_before"] <= 10 * EXPERT_TJ]
for key, margin in [("mmd", True), ("mmd_before", True), ("tj", False), ("ec", False)]:
    best = min(rows, key=lambda r: mean(r[key]))
    kept = [r for r in rows if r is best or paired_t(r[key], best[key]) < T_CRIT
            or (margin and mean(r[key]) <= 1.01 * mean(best[key]))]
    dropped = [(r["label"], round(paired_t(r[key], best[key]), 2)) for r in rows if r not in kept]
    print(f"{key}: lowest {best['label']} {mean(best[key]):.4f}; dropped {dropped}")
    rows = kept
chosen = min(rows, key=lambda r: (r["passes"], mean(r["mmd"])))
print("chosen:", chosen["label"])
