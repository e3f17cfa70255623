"""The command line: outputs, atomicity on bad input, the replay page in a real browser."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import time
from pathlib import Path
from typing import Any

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


def _payload(html: Path) -> dict[str, Any]:
    """The data block of a replay page (format echinus-replay/2, docs/formats.md)."""
    m = re.search(r'<script type="application/json" id="echinus-data">(.*?)</script>', html.read_text(), re.S)
    assert m is not None
    data: dict[str, Any] = json.loads(m.group(1))
    return data


def _chromium_status(tmp_path: Path, url: str) -> tuple[dict[str, str], float]:
    """Open ``url`` in headless Chromium; the page's status attributes (what it drew) and the wall time [s]
    of the whole browser run (printed, never asserted)."""
    cmd = [str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           f"--user-data-dir={tmp_path / 'profile'}", "--virtual-time-budget=15000", "--dump-dom", url]
    t0 = time.perf_counter()
    dom = subprocess.run(cmd, capture_output=True, text=True, timeout=120).stdout
    wall = time.perf_counter() - t0
    m = re.search(r'<div id="echinus-status"([^>]*)>', dom)
    assert m is not None, dom[-2000:]
    attrs = dict(re.findall(r'data-([a-z-]+)="([^"]*)"', m.group(1)))
    assert 'class="plot-container plotly"' in dom and ">play<" in dom and "echinus-slider" in dom
    return attrs, wall


def test_replay_data_round_trips_within_its_fixed_point_steps(tmp_path: Path) -> None:
    """Packed frames decode to the trajectory within half a quantisation step, at the playback rate."""
    from echinus.eval.replay_html import FRAME_RATE, LENGTH_UNIT, QUAT_SCALE, decode

    out = tmp_path / "run"
    assert main(["run", "--path", "line", "--plant", "nominal", "--timeout", "12", "--out", str(out),
                 "--quiet"]) == 0
    d = _payload(out / "replay.html")
    names, rows = read_csv(out / "trajectory.csv")
    col = {n: i for i, n in enumerate(names)}
    t = rows[:, col["t"]]
    ft = decode(d, "t", "<i4") * d["time_unit"] + d["t0"]
    idx = np.searchsorted(t, ft - 5e-4)  # the rows the frames were taken from (times to 1 ms)
    assert d["frames"] == len(ft) and idx[0] == 0 and idx[-1] == len(t) - 1
    assert np.max(np.diff(ft)) <= 1 / FRAME_RATE + 0.011 and len(ft) >= FRAME_RATE * (t[-1] - t[0])
    tol = 0.5 * LENGTH_UNIT * (1 + 1e-6)
    pos = decode(d, "pos", "<i4").reshape(-1, 3) * LENGTH_UNIT
    assert np.max(np.abs(pos - rows[idx][:, [col["pos_0"], col["pos_1"], col["pos_2"]]])) <= tol + 1e-8
    legs = decode(d, "leg", "<i4").reshape(len(ft), -1) * LENGTH_UNIT
    assert np.max(np.abs(legs - rows[idx][:, [col[f"leg_{i}"] for i in range(12)]])) <= tol + 1e-8
    q = decode(d, "quat", "<i2").reshape(-1, 4) / QUAT_SCALE
    q_ref = rows[idx][:, [col[f"quat_{i}"] for i in range(4)]]
    assert np.max(np.abs(q - q_ref / np.linalg.norm(q_ref, axis=1, keepdims=True))) <= 0.5 / QUAT_SCALE + 1e-8


@pytest.mark.skipif(CHROMIUM is None, reason="headless Chromium not found (apt-get install chromium)")
def test_default_s_run_replay_is_small_and_renders_in_headless_chromium(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    assert main(["run", "--out", str(out), "--quiet"]) == 0  # the default job: S path, prototype plant
    html = out / "replay.html"
    size = html.stat().st_size
    assert size <= 10_000_000  # issue 9: the S-run replay <= 10 MB (it was 63 MB)
    names, rows = read_csv(out / "trajectory.csv")
    d = _payload(html)
    s, wall = _chromium_status(tmp_path, html.as_uri())
    print(f"replay.html {size / 1e6:.2f} MB, {s['frames']} frames: drawn {s['load-ms']} ms after its script "
          f"started, {s['since-page-start-ms']} ms after navigation; headless Chromium run {wall:.2f} s")
    assert s["drawn"] == "1" and int(s["canvases"]) >= 1 and int(s["frames"]) == d["frames"]
    assert s["planes"] == "1" and s["boxes"] == "0"  # flat ground
    # The page's own decoding (DataView, little-endian) gives the run's last centre and leg length.
    last = np.array([float(v) for v in s["last"].split(",")])
    ref = rows[-1, [names.index("pos_0"), names.index("pos_1"), names.index("pos_2"), names.index("leg_11")]]
    assert np.max(np.abs(last - ref)) <= 1.01e-4  # 0.05 mm packing + 0.05 mm printing to 4 decimals


@pytest.mark.skipif(CHROMIUM is None, reason="headless Chromium not found (apt-get install chromium)")
def test_replay_draws_boards_and_heightfields(tmp_path: Path) -> None:
    from echinus.eval.runs import RunConfig

    heights = [[0.0, 0.02, 0.04, 0.02], [0.01, 0.05, 0.08, 0.03], [0.0, 0.03, 0.06, 0.01]]
    cfg = tmp_path / "boards.toml"
    cfg.write_text('[run]\nplant = "nominal"\npath = "line"\ntimeout = 6.0\n'
                   '[terrain]\npreset = "boards"\nseed = 3\n'
                   f"[[terrain.heightfield]]\nheights = {heights}\ncell_size = 0.1\norigin = [2.0, -1.5]\n")
    out = tmp_path / "run"
    assert main(["run", "--config", str(cfg), "--out", str(out), "--quiet"]) == 0
    n_boxes = sum(p.kind == "box" for p in RunConfig.from_toml(cfg).terrain.primitives)
    d = _payload(out / "replay.html")
    assert n_boxes > 20 and d["terrain"]["boxes"] == n_boxes and d["terrain"]["planes"] == 1
    s, wall = _chromium_status(tmp_path, (out / "replay.html").as_uri() + "#t=3")
    print(f"boards replay: drawn {s['load-ms']} ms after its script started; Chromium run {wall:.2f} s")
    assert s["drawn"] == "1" and int(s["boxes"]) == d["terrain"]["boxes"] and s["planes"] == "1"
    assert int(s["heightfield-triangles"]) == 2 * (3 - 1) * (4 - 1)
    # The player: "play" at 64x from the start runs the slider to the last frame and stops there.
    clicks = ('<script>var w = setInterval(function () { var s = document.getElementById("echinus-status");'
              ' if (s.dataset.drawn !== "1") return; clearInterval(w);'
              ' document.getElementById("echinus-speed").value = "64"; document.getElementById("echinus-play").click();'
              ' setTimeout(function () { s.dataset.played = document.getElementById("echinus-slider").value + "/" +'
              ' document.getElementById("echinus-play").textContent; }, 3000); }, 50);</script></body>')
    play = tmp_path / "play.html"
    page = (out / "replay.html").read_text()
    play.write_text(page[:page.rindex("</body>")] + clicks + "</html>\n")
    s, _ = _chromium_status(tmp_path, play.as_uri())
    assert s.get("played") == f"{d['frames'] - 1}/play"


def test_replay_payload_without_terrain_and_bad_input() -> None:
    from echinus.eval.replay_html import decode, replay_payload
    from echinus.model.robot import RobotSpec

    spec = RobotSpec.paper12()
    t = np.arange(5) * 0.5
    pos = np.c_[0.1 * t, np.zeros(5), np.full(5, 0.2)]
    quat = np.tile([2.0, 0.0, 0.0, 0.0], (5, 1))  # not unit: normalised when packed
    legs = np.full((5, 12), 0.25)
    d = replay_payload(spec, t, pos, quat, legs)
    assert d["terrain"]["boxes"] == 0 and d["terrain"]["planes"] == 0 and d["path"] == []
    assert d["frames"] == 5 and np.all(decode(d, "quat", "<i2").reshape(5, 4)[:, 0] == 32767)
    with pytest.raises(ValueError, match="leg_lengths has 11 columns; the robot has 12 legs"):
        replay_payload(spec, t, pos, quat, legs[:, :11])
    with pytest.raises(ValueError, match="same number"):
        replay_payload(spec, t, pos[:4], quat, legs)
    bad = pos.copy()
    bad[2, 0] = np.nan
    with pytest.raises(ValueError, match="position has values that are not finite"):
        replay_payload(spec, t, bad, quat, legs)
