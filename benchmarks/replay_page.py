"""Size and load time of ``replay.html`` (issue 9: <= 10 MB for the S run, drawn in headless Chromium in < 3 s).

    python benchmarks/replay_page.py                 # the default S run (echinus run), 3 loads
    python benchmarks/replay_page.py --page FILE     # an existing page (e.g. one written by an older echinus)
    python benchmarks/replay_page.py --repeats 5 --json replay_page.json

Per load it prints the page's own figures (``echinus-status``, set once plotly has drawn the scene):
the time from navigation start to drawn and from its script's start to drawn [ms], and the wall time
and CPU time of the whole headless Chromium process [s] (browser start-up included), and the load
average (on a shared machine the wall times scale with it). Prints, never asserts.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import shutil
import subprocess
import tempfile
import time
from pathlib import Path


def load(chromium: str, page: Path, profile: Path) -> dict[str, float | str]:
    cmd = [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           f"--user-data-dir={profile}", "--virtual-time-budget=15000", "--dump-dom", page.as_uri()]
    t0, r0 = time.perf_counter(), resource.getrusage(resource.RUSAGE_CHILDREN)
    dom = subprocess.run(cmd, capture_output=True, text=True, timeout=300).stdout
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    # CPU of the browser and the processes it reaped (renderer, GPU): what the load costs on a free machine.
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    out: dict[str, float | str] = {"chromium_wall_s": time.perf_counter() - t0, "chromium_cpu_s": cpu}
    m = re.search(r'<div id="echinus-status"([^>]*)>', dom)
    if m:
        out.update(dict(re.findall(r'data-([a-z-]+)="([^"]*)"', m.group(1))))
    out["plotly_rendered"] = "yes" if 'class="plot-container plotly"' in dom else "no"
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--page", type=Path, help="an existing replay.html (default: write the S run's)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    chromium = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
    if chromium is None:
        raise SystemExit("headless Chromium not found (apt-get install chromium)")
    with tempfile.TemporaryDirectory() as tmp:
        page = a.page
        if page is None:
            from echinus.cli import main as cli

            t0 = time.perf_counter()
            assert cli(["run", "--out", f"{tmp}/demo", "--quiet"]) == 0
            print(f"echinus run (S path, prototype plant) with its replay.html: {time.perf_counter() - t0:.1f} s")
            page = Path(tmp) / "demo" / "replay.html"
        size = page.stat().st_size
        print(f"{page.name}: {size:,} bytes ({size / 1e6:.2f} MB)")
        rows = []
        for i in range(a.repeats):
            r = load(chromium, page, Path(tmp) / f"profile{i}")
            rows.append(r)
            print(f"load {i + 1}: drawn {r.get('drawn', '?')}, {r.get('since-page-start-ms', '?')} ms after "
                  f"navigation ({r.get('load-ms', '?')} ms after its script started), frames {r.get('frames', '?')}; "
                  f"Chromium process {r['chromium_wall_s']:.2f} s wall, {r['chromium_cpu_s']:.2f} s CPU")
        print(f"load average {' '.join(f'{v:.1f}' for v in os.getloadavg())} on {os.cpu_count()} CPUs")
        if a.json:
            a.json.write_text(json.dumps({"bytes": size, "loads": rows}, indent=1))


if __name__ == "__main__":
    main()
