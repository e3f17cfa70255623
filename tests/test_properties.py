"""Property-based tests (issue 13): any config table, any file bytes, any serial stream.

Each property is either a clear ConfigError or a valid object, never another exception; the frame
decoder never raises and always finds a valid frame after garbage. Examples are few (50-100) and
unbounded by time, so the suite stays quick; hypothesis draws them from its own recorded seed.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from echinus.control.gaitfile import GaitFile
from echinus.control.routes import Route
from echinus.eval.runs import RUN_KEYS, RunConfig
from echinus.hw.wire import MAX_PAYLOAD, OVERHEAD, FrameDecoder, encode_frame
from echinus.model.robot import RobotSpec
from echinus.sim.scenario import SIM_KEYS, Scenario
from echinus.util.files import read_csv
from echinus.util.validation import ConfigError

# ECHINUS_HYPOTHESIS_EXAMPLES=600 for a deeper search (about a minute); the suite uses 60.
SETTINGS = settings(max_examples=int(os.environ.get("ECHINUS_HYPOTHESIS_EXAMPLES", 60)), deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])

scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-10**20, 10**20), st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, 1, 2, 12, 1e-3, 0.05, 0.2, 1e7, "paper12", "fibonacci3", "boards", "flat", "s", "closed",
                     "nominal", "omni", ""]),
    st.text(max_size=8),
)
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                        st.dictionaries(st.text(max_size=6), inner, max_size=3)),
                      max_leaves=12)
ROBOT_KEYS = sorted(RobotSpec._KEYS)
TERRAIN_KEYS = ["plane", "box", "heightfield", "preset", "seed", "max_height", "slope_deg"]
CONTACT_KEYS = ["k_n", "c_n", "k_s", "c_s", "mu_s", "restitution", "mass"]


def table(keys: list[str]) -> st.SearchStrategy[dict[str, Any]]:
    return st.dictionaries(st.one_of(st.sampled_from(keys), st.text(max_size=5)), values, max_size=4)


def _none_or_config_error(build: Any) -> None:
    try:
        build()
    except ConfigError:
        pass


@SETTINGS
@given(st.fixed_dictionaries({}, optional={
    "run": table(sorted(RUN_KEYS)), "robot": table(ROBOT_KEYS), "terrain": table(TERRAIN_KEYS),
    "contact": table(CONTACT_KEYS), "path": table(["preset", "points", "closed", "name"]),
    "sensors": table(["imu_rate", "imu_noise", "camera_rate", "camera_dropout"])}))
def test_any_run_table_is_a_config_or_a_config_error(data: dict[str, Any]) -> None:
    _none_or_config_error(lambda: RunConfig.from_dict(data, "run.toml"))


@SETTINGS
@given(st.fixed_dictionaries({}, optional={
    "robot": table(ROBOT_KEYS), "terrain": table(TERRAIN_KEYS), "contact": table(CONTACT_KEYS),
    "sim": table(sorted(SIM_KEYS))}))
def test_any_scenario_table_is_a_scenario_or_a_config_error(data: dict[str, Any]) -> None:
    _none_or_config_error(lambda: Scenario.from_dict(data, "s.toml"))


@SETTINGS
@given(st.binary(max_size=300), st.sampled_from(["toml", "csv", "path", "gait"]))
def test_any_bytes_as_a_file_is_read_or_refused(blob: bytes, kind: str) -> None:
    with tempfile.TemporaryDirectory() as d:
        f = Path(d) / ("x.csv" if kind in ("csv", "gait") else "x.toml")
        f.write_bytes(blob)
        if kind == "gait":
            f.with_suffix(".json").write_bytes(blob)
        load = {"toml": Scenario.from_toml, "csv": Route.from_csv, "path": Route.from_toml, "gait": GaitFile.read}
        _none_or_config_error(lambda: load[kind](f))
        _none_or_config_error(lambda: read_csv(f))


frames = st.builds(lambda t, s, p: encode_frame(t, s, p), st.integers(0, 255), st.integers(0, 255),
                   st.binary(max_size=MAX_PAYLOAD))


@settings(max_examples=100, deadline=None)
@given(st.binary(max_size=200), frames, st.integers(1, 17))
def test_decoder_never_raises_and_resynchronises(garbage: bytes, frame: bytes, chunk: int) -> None:
    # A false header in the garbage can hold up to one longest frame (OVERHEAD + MAX_PAYLOAD bytes)
    # before its CRC fails and the decoder rescans; every frame after that decodes.
    d = FrameDecoder()
    k = (MAX_PAYLOAD + OVERHEAD) // len(frame) + 2
    stream = garbage + frame * k
    got = []
    for i in range(0, len(stream), chunk):
        got += d.feed(stream[i : i + chunk])
    want = FrameDecoder().feed(frame)
    assert len(want) == 1
    assert got and all((g.type, g.seq, g.payload) == (want[0].type, want[0].seq, want[0].payload)
                       for g in got[-2:])
    assert len(got) >= 2


def test_properties_cover_the_keys() -> None:
    # The strategies draw real keys, so the properties reach the checks and not only "unknown key".
    assert "seed" in RUN_KEYS and "duration" in SIM_KEYS and "preset" in ROBOT_KEYS
    with pytest.raises(ConfigError):
        RunConfig.from_dict({"run": {"seed": -1}})
