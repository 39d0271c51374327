"""Bad input raises a Python exception of its own class that names the argument; the Rust
errors keep their messages."""

import json

import numpy as np
import pytest

import xflowmp
from conftest import RPM_GOAL, RPM_START, WEIGHTS

CLASSES = {
    "ArgumentError": (ValueError,),
    "ShapeError": (xflowmp.ArgumentError, ValueError),
    "DtypeError": (TypeError,),
    "NonFiniteError": (xflowmp.ArgumentError, ValueError),
    "InvalidTaskError": (ValueError,),
    "InvalidEndpointError": (ValueError,),
    "SettingsError": (ValueError,),
    "BadRecordError": (xflowmp.SettingsError,),
    "DimensionMismatchError": (xflowmp.SettingsError,),
    "NoSamplesError": (xflowmp.SettingsError,),
    "SplineProjectionOfGridModelError": (xflowmp.SettingsError,),
    "SdeNeedsStochasticSolverError": (xflowmp.SettingsError,),
    "StochasticSolverNeedsSdeError": (xflowmp.SettingsError,),
    "NoScoreNetworkError": (xflowmp.SettingsError,),
    "VelocityLimitsError": (xflowmp.SettingsError,),
    "InvalidSettingError": (ValueError,),
    "WorldError": (),
    "BridgeError": (),
    "NetError": (),
    "WeightsNotFoundError": (xflowmp.NetError, FileNotFoundError),
    "IntegrateError": (),
    "LimitsError": (),
    "MotionError": (),
    "EvalError": (),
    "KinematicsError": (),
}


def test_every_error_kind_has_its_class_under_xflowmp_error():
    for name, bases in CLASSES.items():
        cls = getattr(xflowmp, name)
        assert issubclass(cls, xflowmp.XflowmpError), name
        assert cls.__module__ == "xflowmp" and cls.__doc__, name
        for base in bases:
            assert issubclass(cls, base), (name, base)


@pytest.mark.parametrize(
    "start, goal, cls, message",
    [
        ([0.3, -0.1, 0.0], RPM_GOAL, xflowmp.ShapeError, r"^start: expected shape \(2,\), got \(3,\)$"),
        (RPM_START, np.zeros((2, 1)), xflowmp.ShapeError, r"^goal: expected shape \(2,\), got \(2, 1\)$"),
        (np.array([0, 1]), RPM_GOAL, xflowmp.DtypeError, r"^start: expected dtype float32 or float64, got int64$"),
        (RPM_START, np.array([1 + 0j, 0j]), xflowmp.DtypeError, r"^goal: expected dtype float32 or float64"),
        (RPM_START, "here", xflowmp.DtypeError, r"^goal: expected an array of floats, got str"),
        ([np.nan, 0.1], RPM_GOAL, xflowmp.NonFiniteError, r"^start: NaN at flat index 0"),
        (RPM_START, [0.1, np.inf], xflowmp.NonFiniteError, r"^goal: inf at flat index 1"),
    ],
)
def test_a_bad_start_or_goal_names_the_argument(rpm, start, goal, cls, message):
    with pytest.raises(cls, match=message):
        rpm.plan(start, goal, n=1)


def test_bad_counts_and_endpoints(rpm):
    with pytest.raises(xflowmp.ArgumentError, match="^n: 0 samples"):
        rpm.plan(RPM_START, RPM_GOAL, n=0)
    with pytest.raises(xflowmp.ArgumentError, match="^n: -1 is outside"):
        rpm.plan(RPM_START, RPM_GOAL, n=-1)
    with pytest.raises(xflowmp.DtypeError, match="^n: expected an integer, got str"):
        rpm.plan(RPM_START, RPM_GOAL, n="3")
    with pytest.raises(xflowmp.ArgumentError, match="^seed: -2 is outside"):
        rpm.plan(RPM_START, RPM_GOAL, n=1, seed=-2)
    with pytest.raises(xflowmp.ArgumentError, match="^shape: -1 is outside"):
        rpm.plan(RPM_START, RPM_GOAL, n=1, shape=-1)
    # numpy integers are integers.
    assert rpm.plan(RPM_START, RPM_GOAL, n=np.int64(1), seed=np.uint8(2)).motions.shape[0] == 1
    with pytest.raises(xflowmp.ArgumentError, match="^shape: 1 given, but the model is not class-conditioned"):
        rpm.plan(RPM_START, RPM_GOAL, n=1, shape=1)
    # The Rust message of PlanError::InvalidEndpoint: the circle at (0.11545, -0.12676).
    with pytest.raises(xflowmp.InvalidEndpointError, match=r"^invalid start: start .* is in collision"):
        rpm.plan([0.11545, -0.12676], RPM_GOAL, n=1)
    with pytest.raises(xflowmp.InvalidEndpointError, match=r"^invalid goal: goal .* outside the bounds"):
        rpm.plan(RPM_START, [1.5, 0.0], n=1)


def test_a_missing_weights_file_names_the_path(tmp_path):
    missing = tmp_path / "none.safetensors"
    with pytest.raises(xflowmp.WeightsNotFoundError, match="^path: no weights file at .*none.safetensors"):
        xflowmp.Planner.from_weights(missing)
    with pytest.raises(FileNotFoundError):
        xflowmp.Planner.from_weights(str(missing))


def test_a_scalar_of_the_wrong_type_is_a_type_error_noting_the_argument(rpm_weights):
    with pytest.raises(TypeError) as info:
        xflowmp.Planner.from_weights(rpm_weights, tracking="high")
    assert any("tracking" in note for note in getattr(info.value, "__notes__", [])), info.value
    with pytest.raises(xflowmp.ArgumentError, match="^seed: -1 is outside"):
        xflowmp.Planner.from_weights(rpm_weights, seed=-1)


def test_a_malformed_sampler_record_raises_the_settings_error_of_its_kind(tmp_path):
    # A safetensors file is an 8-byte header length, a JSON header and the tensors' bytes; the
    # legacy LASA file records no checksums, so its metadata may be edited.
    data = (WEIGHTS.parent / "legacy" / "lasa-xflowmp-grid-before-checksums.safetensors").read_bytes()
    n = int.from_bytes(data[:8], "little")
    header = json.loads(data[8:8 + n])
    header["__metadata__"]["xflowmp.sampler"] = "{not json"
    text = json.dumps(header).encode()
    text += b" " * (-len(text) % 8)
    edited = tmp_path / "edited.safetensors"
    edited.write_bytes(len(text).to_bytes(8, "little") + text + data[8 + n:])
    with pytest.raises(xflowmp.BadRecordError, match=r"^invalid settings: xflowmp.sampler in the weights file: "):
        xflowmp.Planner.from_weights(edited)


def test_a_file_that_is_not_a_weights_file_raises_the_nets_error(tmp_path):
    junk = tmp_path / "junk.safetensors"
    junk.write_bytes(b"not a safetensors file")
    with pytest.raises(xflowmp.NetError, match="safetensors"):
        xflowmp.Planner.from_weights(junk)
