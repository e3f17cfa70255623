"""Ctrl-C and SIGTERM stop a command and its workers (issue 24): a sweep with local worker processes is
started as a real subprocess, signalled once its workers run, and must be gone, workers included, with
what finished committed. The bound (20 s) is generous for a loaded 2-core machine; it fails on a hang. The
sweep (64 trials on a 40 m line) is long enough that it cannot finish before the signal, even on a fast CPU."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("pyarrow.parquet", reason="the sweep writes parquet: pip install 'echinus[sweep]'")

LONG = """
[base.run]
plant = "nominal"
timeout = 600.0
[base.path]
points = [[0.0, 0.0], [40.0, 0.0]]
[sweep]
seeds = 32
stuck_time = 0
[sweep.grid]
"gait.alpha_deg" = [10.0, 20.0]
"""


def _children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(d.name))
    return out


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("how", ["sigint-group", "sigterm-parent"])
def test_a_signal_stops_the_sweep_and_its_workers(how: str, tmp_path: Path) -> None:
    f = tmp_path / "s.toml"
    f.write_text(LONG)
    proc = subprocess.Popen([sys.executable, "-m", "echinus.cli", "sweep", str(f), "--out", str(tmp_path / "o"),
                             "--jobs", "2", "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)
    try:
        t0 = time.monotonic()
        workers: list[int] = []
        while len(workers) < 2 and time.monotonic() - t0 < 60:
            time.sleep(0.2)
            workers = [c for c in _children(proc.pid) if _alive(c)]
            assert proc.poll() is None, proc.communicate()
        assert len(workers) >= 2, "the workers never started"
        time.sleep(0.5)
        if how == "sigint-group":  # Ctrl-C in a terminal: the whole foreground process group
            os.killpg(proc.pid, signal.SIGINT)
        else:  # a service manager or `kill`: the parent only
            proc.send_signal(signal.SIGTERM)
        _out, err = proc.communicate(timeout=20)
        deadline = time.monotonic() + 5
        while any(_alive(w) for w in workers) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not [w for w in workers if _alive(w)], "workers left running"
        assert proc.returncode == (130 if how == "sigint-group" else 143), err.decode()
        assert b"Traceback" not in err, err.decode()
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
