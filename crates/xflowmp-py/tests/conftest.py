"""Shared fixtures: the repository, the shipped weights and planners over them."""

from pathlib import Path

import pytest

import xflowmp

ROOT = Path(__file__).resolve().parents[3]
WEIGHTS = ROOT / "fixtures" / "weights"

# `cargo xtask sample`'s default RobotPointMass task (physical units).
RPM_START = [0.305, -0.142]
RPM_GOAL = [-0.700, 0.131]


@pytest.fixture(scope="package")
def root() -> Path:
    return ROOT


@pytest.fixture(scope="package")
def rpm_weights() -> Path:
    return WEIGHTS / "rpm-xflowmp.safetensors"


@pytest.fixture(scope="package")
def rpm(rpm_weights) -> xflowmp.Planner:
    return xflowmp.Planner.from_weights(rpm_weights)


@pytest.fixture(scope="package")
def rpm_plan(rpm) -> xflowmp.Plan:
    return rpm.plan(RPM_START, RPM_GOAL)
