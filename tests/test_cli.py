"""The command line: outputs, atomicity on bad input, the replay page in a real browser."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from echinus.cli import main
from echinus.util.files import read_csv
from echinus.util.meta import __version__


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out.strip() == f"echinus {__version__}"


def test_run_writes_all_outputs_consistently(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert main(["run", "--path", "line", "--plant", "nominal", "--seed", "2", "--out", str(out), "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    names, data = read_csv(out / "trajectory.csv")
    assert names[0] == "t" and "cmd_11" in names and "camera_1" in names and "imu_quat_3" in names
    ct = data[:, names.index("cross_track")]
    assert summary["mean_cross_track_m"] == pytest.approx(float(np.mean(ct)), rel=1e-6)
    assert summary["outcome"] == "reached" and summary["seed"] == 2
    assert summary["config"]["run"]["plant"] == "nominal"
    assert (out / "trajectory.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "replay.html").stat().st_size > 1_000_000  # plotly.js is embedded: works offline


def test_gait_then_replay(tmp_path: Path) -> None:
    assert main(["gait", "--path", "line", "--out", str(tmp_path / "g"), "--quiet", "--timeout", "40"]) == 0
    gait = tmp_path / "g" / "gait.csv"
    assert gait.is_file() and gait.with_suffix(".json").is_file()
    assert main(["replay", str(gait), "--plant", "nominal", "--out", str(tmp_path / "r"), "--quiet",
                 "--no-html"]) == 0
    s = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert s["controller"] == "open" and s["completion"] > 0.3


def test_bad_inputs_give_clear_errors_and_no_partial_output(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "o"
    assert main(["run", "--path", "zigzag", "--out", str(out), "--quiet"]) == 2
    assert "path = 'zigzag' is unknown; allowed: line, s, o, l, eight" in capsys.readouterr().err
    assert not out.exists()
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[gait]\nalpha_deg = 80\nbeta_deg = 70\n")
    assert main(["run", "--config", str(cfg), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "bad.toml" in err and "alpha_deg = 80" in err
    assert not out.exists()
    # A truncated gait file: refused, and an existing output folder is left as it was.
    assert main(["gait", "--path", "line", "--out", str(tmp_path / "g"), "--quiet", "--timeout", "5"]) == 0
    gait = tmp_path / "g" / "gait.csv"
    gait.write_text(gait.read_text()[:200])
    keep = tmp_path / "keep"
    keep.mkdir()
    (keep / "summary.json").write_text('{"old": true}')
    assert main(["replay", str(gait), "--out", str(keep), "--quiet"]) == 2
    assert "truncated or edited" in capsys.readouterr().err
    assert json.loads((keep / "summary.json").read_text()) == {"old": True}
    assert sorted(p.name for p in keep.iterdir()) == ["summary.json"]


CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")


@pytest.mark.skipif(CHROMIUM is None, reason="headless Chromium not found (apt-get install chromium)")
def test_replay_page_renders_in_headless_chromium(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert main(["run", "--path", "line", "--plant", "nominal", "--timeout", "15", "--out", str(out),
                 "--quiet"]) == 0
    cmd = [str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           f"--user-data-dir={tmp_path / 'profile'}", "--virtual-time-budget=8000", "--dump-dom",
           (out / "replay.html").as_uri()]
    dom = subprocess.run(cmd, capture_output=True, text=True, timeout=120).stdout
    # plotly replaced the empty div by a rendered 3-D scene with its slider and play button.
    assert 'class="plot-container plotly"' in dom
    assert "gl-container" in dom or "scene" in dom
    assert ">play<" in dom and "slider" in dom
