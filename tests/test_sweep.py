"""echinus sweep: expansion, resolved configs, resumable local runs, and the same rows on Ray."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

pq = pytest.importorskip("pyarrow.parquet", reason="the sweep writes parquet: pip install 'echinus[sweep]'")

from echinus.tuning import sweep as sw  # noqa: E402
from echinus.util.validation import ConfigError  # noqa: E402

TINY = {
    "base": {"run": {"plant": "nominal", "timeout": 12.0}, "path": {"points": [[0.0, 0.0], [0.25, 0.0]]}},
    "sweep": {"mode": "grid", "seeds": 2, "stuck_time": 5.0, "grid": {"gait.alpha_deg": [15.0, 25.0]}},
}


def _rows(out: Path) -> dict[str, dict[str, Any]]:
    return {r["trial_id"]: r for r in pq.read_table(out / "results.parquet").to_pylist()}


def test_expand_resolve_and_ids() -> None:
    spec = sw.SweepSpec.from_dict({**TINY, "sweep": {**TINY["sweep"], "grid": {
        "gait.alpha_deg": [15.0, 25.0], "terrain.kind": ["slope", "steps", "flat-is-not-a-family"]}}})
    trials = sw.expand(spec)
    assert len(trials) == 2 * 3 * 2 and len({t["id"] for t in trials}) == len(trials)
    cfg = sw.resolve(spec.base, trials[0]["params"], 1)
    assert cfg["gait"]["alpha_deg"] == 15.0 and cfg["terrain"]["kind"] == "slope" and cfg["run"]["seed"] == 1
    assert spec.base["run"] == {"plant": "nominal", "timeout": 12.0}  # the base is not modified
    assert sw.trial_id(spec, trials[0]["params"], trials[0]["seed"]) == trials[0]["id"]  # a pure function
    bad = sw.run_trial((sw.resolve(spec.base, {"terrain.kind": "flat-is-not-a-family"}, 0), 5.0, "x", "r"))
    assert bad["outcome"] == "invalid" and "allowed: boards" in bad["error"]
    steep = sw._build(sw.resolve(spec.base, {"terrain.kind": "slope", "terrain.angle_deg": [12.0, 12.0]}, 0))
    assert steep.terrain.primitives[0].normal[2] == pytest.approx(np.cos(np.radians(12.0)))
    rnd = sw.SweepSpec.from_dict({"sweep": {"mode": "random", "draws": 5, "random_seed": 3, "random": {
        "gait.beta_deg": {"uniform": [60.0, 80.0]}, "contact.mu_s": {"choice": [0.5, 0.8]}}}})
    a, b = sw.expand(rnd), sw.expand(rnd)
    assert [t["params"] for t in a] == [t["params"] for t in b]  # draws from the recorded random_seed
    assert all(60.0 <= t["params"]["gait.beta_deg"] <= 80.0 for t in a)
    with pytest.raises(ConfigError, match="must be dotted"):
        sw.SweepSpec.from_dict({"sweep": {"grid": {"alpha": [1.0]}}})
    with pytest.raises(ConfigError, match="uniform"):
        sw.SweepSpec.from_dict({"sweep": {"mode": "random", "random": {"gait.alpha_deg": [1, 2]}}})


def test_local_sweep_resumes_without_recomputing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    spec = sw.SweepSpec.from_dict(TINY)
    st = sw.run_sweep(spec, tmp_path, jobs=1, limit=1)  # a trial limit: stops with 3 of 4 to do
    assert (st.computed, st.complete, st.figure) == (1, False, None)
    first = _rows(tmp_path)
    # Ctrl-C during the third trial: the second is committed before the interrupt propagates.
    calls = {"n": 0}
    real = sw.run_trial

    def interrupted(job: Any) -> dict[str, Any]:
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        return real(job)

    monkeypatch.setattr(sw, "run_trial", interrupted)
    with pytest.raises(KeyboardInterrupt):
        sw.run_sweep(spec, tmp_path, jobs=1)
    assert len(list((tmp_path / "parts").glob("*.parquet"))) == 1
    monkeypatch.setattr(sw, "run_trial", real)
    st = sw.run_sweep(spec, tmp_path, jobs=2)  # the same command again, now on a pool of 2
    assert (st.total, st.already_done, st.computed, st.complete) == (4, 2, 2, True)
    rows = _rows(tmp_path)
    assert len(rows) == 4 and not list((tmp_path / "parts").glob("*.parquet"))
    for tid, r in first.items():  # untouched: same row, same invocation id
        assert rows[tid] == r
    assert len({r["run_id"] for r in rows.values()}) == 3
    assert all(r["outcome"] in ("reached", "stuck", "timeout") for r in rows.values())
    assert st.figure is not None and st.figure.stat().st_size > 1000
    again = sw.run_sweep(spec, tmp_path, jobs=1)
    assert again.computed == 0 and _rows(tmp_path) == rows


def test_the_example_and_the_cli_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from echinus.cli import main

    ex = Path(__file__).resolve().parents[1] / "examples" / "sweep-quick.toml"
    spec = sw.SweepSpec.from_toml(ex)
    assert len(sw.expand(spec)) == 18 and spec.plot == {"x": "gait.alpha_deg", "y": "gait.beta_deg"}
    bad = tmp_path / "bad.toml"
    bad.write_text('[sweep]\nmode = "latin"\n')
    assert main(["sweep", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "bad.toml: sweep.mode = 'latin' is unknown; allowed: grid, random" in err
    assert main(["sweep", str(ex), "--out", str(tmp_path / "o"), "--address", "auto"]) == 2
    assert "--address is for --executor ray only" in capsys.readouterr().err
