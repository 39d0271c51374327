"""The planner from Python: what a plan holds, the overrides, the GIL, and equality with the CLI."""

import json
import os
import subprocess
import threading
import time

import numpy as np
import pytest

import xflowmp
from conftest import RPM_GOAL, RPM_START, WEIGHTS


def test_a_plan_holds_three_stages_of_physical_motions_with_verdicts_and_timing(rpm, rpm_plan):
    assert (rpm.bench, rpm.dof, rpm.horizon, rpm.num_classes) == ("rpm", 2, 256, 0)
    for stage in (rpm_plan.motions, rpm_plan.projected, rpm_plan.raw):
        assert stage.shape == (25, 256, 6)
        assert stage.dtype == np.float32
        # Physical units: every sample starts at the start and ends at the goal.
        np.testing.assert_allclose(stage[:, 0, :2], np.tile(RPM_START, (25, 1)), atol=1e-6)
        np.testing.assert_allclose(stage[:, -1, :2], np.tile(RPM_GOAL, (25, 1)), atol=1e-6)
    for verdicts in (rpm_plan.verdicts, rpm_plan.projected_verdicts, rpm_plan.raw_verdicts):
        assert set(verdicts) == {"collision_free", "within_limits", "success", "goal_error", "start_error"}
        for v in verdicts.values():
            assert v.shape == (25,)
        np.testing.assert_array_equal(
            verdicts["success"],
            verdicts["collision_free"] & verdicts["within_limits"] & (verdicts["goal_error"] <= 0.01),
        )
    np.testing.assert_array_equal(rpm_plan.feasible, rpm_plan.verdicts["success"])
    assert rpm_plan.repaired.shape == (25,) and rpm_plan.repaired.dtype == np.bool_
    assert len(rpm_plan.repair_errors) == len(rpm_plan.projection_errors) == 25
    # A sample the repair replaced has no repair error; a feasible one was projected.
    for i in np.flatnonzero(rpm_plan.repaired):
        assert rpm_plan.repair_errors[i] is None
    assert all(e is None or isinstance(e, str) for e in rpm_plan.repair_errors + rpm_plan.projection_errors)
    assert rpm_plan.successes == int(rpm_plan.feasible.sum()) >= 1
    assert set(rpm_plan.timing) == {"integrate_s", "project_s", "repair_s", "total_s"}
    assert rpm_plan.timing["total_s"] >= rpm_plan.timing["integrate_s"] > 0
    assert rpm_plan.field_evaluations > 0 and rpm_plan.seed == 0
    assert rpm_plan.duration_s == rpm.normaliser.duration


def test_the_final_feasible_motions_pass_the_environments_collision_check(rpm, rpm_plan):
    free = rpm.environment.is_collision_free(rpm_plan.motions)
    assert free[rpm_plan.feasible].all()
    np.testing.assert_array_equal(free, rpm_plan.verdicts["collision_free"])


def test_the_plan_is_bitwise_the_motions_cargo_xtask_sample_writes(root, tmp_path, rpm_plan):
    # `cargo xtask sample`, or the xtask binary named by XFLOWMP_XTASK (.ci/run: the one built
    # from the Rust tests' compiled crates, so that CI compiles nothing again for it).
    xtask = os.environ.get("XFLOWMP_XTASK")
    command = [xtask] if xtask else ["cargo", "xtask"]
    out, svg = tmp_path / "plan.json", tmp_path / "plan.svg"
    subprocess.run(
        command + ["sample", "--bench", "rpm", "--seed", "0", "--n", "25",
                   "--out", str(out), "--plot", str(svg)],
        cwd=root, check=True,
    )
    cli = json.loads(out.read_text())
    assert (cli["start"], cli["goal"], cli["seed"], cli["samples"]) == (RPM_START, RPM_GOAL, 0, 25)
    for key, ours in (("motions", rpm_plan.motions), ("projected_motions", rpm_plan.projected),
                      ("raw_motions", rpm_plan.raw)):
        # The JSON holds the f32 values' shortest decimal forms, which read back exactly.
        theirs = np.asarray(cli[key], dtype=np.float64).astype(np.float32).reshape(ours.shape)
        np.testing.assert_array_equal(theirs.view(np.uint32), ours.view(np.uint32), err_msg=key)
    assert cli["feasible"] == rpm_plan.feasible.tolist()
    assert cli["repaired"] == int(rpm_plan.repaired.sum())


def test_a_seed_gives_one_plan_and_another_seed_another(rpm, rpm_plan):
    again = rpm.plan(np.array(RPM_START), np.array(RPM_GOAL, dtype=np.float32), n=25, seed=0)
    assert np.array_equal(again.motions, rpm_plan.motions)
    other = rpm.plan(RPM_START, RPM_GOAL, n=4, seed=1)
    assert other.motions.shape == (4, 256, 6) and other.seed == 1
    assert not np.array_equal(other.raw, rpm_plan.raw[:4])


def test_overrides_replace_one_recorded_setting_each(rpm, rpm_weights):
    recorded = rpm.settings
    assert recorded["guidance"] is not None
    p = xflowmp.Planner.from_weights(
        rpm_weights, solver={"solver": "rk4", "steps": 3}, guidance="off", tracking=0.5, seed=7
    )
    s = p.settings
    assert s["solver"] == {"solver": "rk4", "steps": 3}
    assert s["form"] == "probability_flow"
    assert "guidance" not in s or s["guidance"] is None
    assert s["derivative_tracking"] == 0.5
    assert s["repair_weight"] == recorded["repair_weight"]
    assert p.seed == 7
    plan = p.plan(RPM_START, RPM_GOAL, n=2)
    assert plan.seed == 7
    # Guidance as JSON text, a stochastic solver as JSON text.
    g = dict(recorded["guidance"], strength=0.5)
    q = xflowmp.Planner.from_weights(rpm_weights, guidance=json.dumps(g),
                                     solver='{"solver": "euler_maruyama", "steps": 4}')
    assert q.settings["guidance"]["strength"] == 0.5
    assert q.settings["form"] == "sde"
    assert xflowmp.Planner.from_weights(rpm_weights, guidance=False).settings.get("guidance") is None


def test_bad_overrides_raise_exceptions_that_name_them(rpm_weights):
    with pytest.raises(xflowmp.ArgumentError, match="^solver: "):
        xflowmp.Planner.from_weights(rpm_weights, solver={"solver": "leapfrog"})
    with pytest.raises(xflowmp.ArgumentError, match="^guidance: "):
        xflowmp.Planner.from_weights(rpm_weights, guidance={"start": 0.5})
    with pytest.raises(xflowmp.InvalidSettingError, match="derivative_tracking"):
        xflowmp.Planner.from_weights(rpm_weights, tracking=-1.0)
    with pytest.raises(xflowmp.ArgumentError, match="^bench: .*trained on 'rpm'"):
        xflowmp.Planner.from_weights(rpm_weights, bench="kinova")
    with pytest.raises(xflowmp.ArgumentError, match="^bench: unknown benchmark"):
        xflowmp.Planner.from_weights(rpm_weights, bench="maze")


def test_the_gil_is_released_while_it_plans(rpm):
    # With the GIL held, no Python code could run in the middle of the call.
    span = {}

    def plan():
        span["start"] = time.perf_counter()
        rpm.plan(RPM_START, RPM_GOAL, n=25, seed=3)
        span["end"] = time.perf_counter()

    worker = threading.Thread(target=plan)
    ticks = []
    worker.start()
    while worker.is_alive():
        ticks.append(time.perf_counter())
        time.sleep(0.001)
    worker.join()
    a, b = span["start"], span["end"]
    middle = [t for t in ticks if a + 0.25 * (b - a) < t < a + 0.75 * (b - a)]
    assert middle, "the main thread never ran while the planner planned"


def test_other_benchmarks_plan_with_their_own_environments():
    lasa = xflowmp.Planner.from_weights(WEIGHTS / "lasa-xflowmp.safetensors")
    assert lasa.bench == "lasa" and lasa.num_classes == 30
    n = lasa.normaliser
    start, goal = n.center + 0.5 * n.radius, n.center - 0.1 * n.radius
    plan = lasa.plan(start, goal, n=2, shape=3)
    assert plan.motions.shape == (2, lasa.horizon, 6)
    with pytest.raises(xflowmp.ArgumentError, match="^shape: the model needs a shape id"):
        lasa.plan(start, goal, n=2)
    with pytest.raises(xflowmp.ArgumentError, match="^shape: 30 is outside"):
        lasa.plan(start, goal, n=2, shape=30)

    arm = xflowmp.Planner.from_weights(WEIGHTS / "kinova-xflowmp.safetensors")
    assert (arm.bench, arm.dof) == ("kinova", 7)
    env = arm.environment
    home = xflowmp.Gen3().home
    goal = home + np.array([0.4, 0.2, 0.0, -0.2, 0.0, 0.2, 0.0])
    assert env.is_free(home) and env.is_free(goal)
    plan = arm.plan(home, goal, n=2)
    assert plan.motions.shape == (2, 256, 21)
    np.testing.assert_allclose(plan.motions[:, -1, :7], np.tile(goal, (2, 1)), atol=1e-5)
