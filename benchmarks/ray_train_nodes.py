"""The speed-up of `echinus train --executor ray` from a second Ray node (issue 23, item 2).

Starts a local Ray cluster (``ray.cluster_utils.Cluster``: a head node of ``--node-cpus`` CPUs), then runs
the same ``echinus train CONFIG --executor ray --address ADDR`` with one node and with two (a second node
of ``--node-cpus`` CPUs added before a two-node run, removed after it), alternating, ``--repeats`` times
each, a fresh ``--out`` every run. Per run it prints the wall time of the whole command, the process CPU
time of the driver (the ``echinus train`` process) and of the cluster's processes (raylets, workers, GCS;
sampled every 0.2 s, so a worker that exits between samples loses at most 0.2 s), and the load average at
the start. Every run's ``policy.toml``, ``train.json`` and ``learning_curve.png`` are compared byte for
byte with the first run's: the training is seeded, so the node count must not change it.

Two nodes on one machine share its cores: on a 2-core box a 2 x 1-CPU cluster can at best halve the
trials' wall time, and other load takes its share first (compare the CPU time, which load does not
inflate, with the wall time).

    PYTHONPATH=src python benchmarks/ray_train_nodes.py                      # train-quick, 2 repeats
    PYTHONPATH=src python benchmarks/ray_train_nodes.py --repeats 3 --config my-short.toml --json nodes.json
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import psutil

COMPARED = ("policy.toml", "train.json", "learning_curve.png")


class TreeCPU:
    """CPU seconds used by the processes under ``root`` (itself excluded) while running: the last sample
    of every pid seen, minus what each had at the start."""

    def __init__(self, root: int, skip: set[int]) -> None:
        self.root, self.skip = psutil.Process(root), skip
        self.start: dict[int, float] = {}
        self.last: dict[int, float] = {}
        self.raylet: dict[int, int] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _sample(self) -> dict[int, float]:
        out = {}
        for p in self.root.children(recursive=True):
            if p.pid in self.skip:
                continue
            try:
                t = p.cpu_times()
                out[p.pid] = t.user + t.system
                if p.pid not in self.raylet:  # which raylet's tree (node) it belongs to, if any
                    chain = [p, *p.parents()]
                    self.raylet[p.pid] = next((q.pid for q in chain if q.name().startswith("raylet")), 0)
            except psutil.Error:
                pass
        return out

    def _run(self) -> None:
        while not self._stop.wait(0.2):
            self.last.update(self._sample())

    def __enter__(self) -> TreeCPU:
        self.start = self._sample()
        self.last = dict(self.start)
        self._thread.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self._stop.set()
        self._thread.join()
        self.last.update(self._sample())

    @property
    def seconds(self) -> float:
        return sum(t - self.start.get(pid, 0.0) for pid, t in self.last.items())

    def by_node(self) -> list[float]:
        """CPU seconds of each raylet's tree (the raylet and its workers), largest first."""
        per: dict[int, float] = {}
        for pid, t in self.last.items():
            if self.raylet.get(pid):
                per[self.raylet[pid]] = per.get(self.raylet[pid], 0.0) + t - self.start.get(pid, 0.0)
        return sorted(per.values(), reverse=True)


def run_once(config: Path, address: str, out: Path, jobs: int, cluster_root: int) -> dict[str, Any]:
    cmd = [sys.executable, "-m", "echinus.cli", "train", str(config), "--out", str(out), "--executor", "ray",
           "--address", address, "--jobs", str(jobs)]
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    with open(out.with_suffix(".log"), "w") as log:
        proc = psutil.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)
        with TreeCPU(cluster_root, skip={proc.pid}) as cluster:
            drv = 0.0
            while proc.poll() is None:
                try:
                    t = proc.cpu_times()
                    drv = t.user + t.system + t.children_user + t.children_system
                except psutil.Error:
                    pass
                time.sleep(0.2)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({proc.returncode}); see {out.with_suffix('.log')}")
    return {"wall_s": wall, "driver_cpu_s": drv, "cluster_cpu_s": cluster.seconds,
            "node_cpu_s": cluster.by_node(), "load1": load}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", type=Path, default=Path("examples/train-quick.toml"))
    ap.add_argument("--repeats", type=int, default=2, help="runs per node count, alternating")
    ap.add_argument("--node-cpus", type=int, default=1, help="CPUs of each node")
    ap.add_argument("--jobs", type=int, default=2, help="echinus train --jobs: trials go in 4 x jobs chunks")
    ap.add_argument("--json", type=Path, help="also write the runs here")
    args = ap.parse_args(argv)

    from ray.cluster_utils import Cluster

    work = Path(tempfile.mkdtemp(prefix="ray_train_nodes_"))
    config = args.config

    cpu = "unknown CPU"
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            cpu = line.split(":", 1)[1].strip()
            break
    print(f"{cpu}, {os.cpu_count()} logical CPUs; {args.config}; nodes of {args.node_cpus} CPU")

    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": args.node_cpus, "include_dashboard": False})
    runs: list[dict[str, Any]] = []
    first: dict[str, bytes] = {}
    try:
        for rep in range(args.repeats):
            for nodes in (1, 2):
                extra = cluster.add_node(num_cpus=args.node_cpus) if nodes == 2 else None
                if extra is not None:
                    cluster.wait_for_nodes()
                out = work / f"n{nodes}-r{rep}"
                r = {"nodes": nodes, "repeat": rep, **run_once(config, cluster.address, out, args.jobs, os.getpid())}
                got = {f: (out / f).read_bytes() for f in COMPARED}
                first = first or got
                r["same_as_first"] = all(got[f] == first[f] for f in COMPARED)
                runs.append(r)
                per_node = " + ".join(f"{c:.1f}" for c in r["node_cpu_s"])
                print(f"nodes {nodes}  repeat {rep}  wall {r['wall_s']:6.1f} s  driver CPU {r['driver_cpu_s']:5.1f} s  "
                      f"cluster CPU {r['cluster_cpu_s']:5.1f} s (per node {per_node})  load {r['load1']:.2f}  "
                      f"outputs {'identical' if r['same_as_first'] else 'DIFFERENT'}", flush=True)
                if extra is not None:
                    cluster.remove_node(extra)
    finally:
        cluster.shutdown()

    med = {n: statistics.median(r["wall_s"] for r in runs if r["nodes"] == n) for n in (1, 2)}
    pairs = [a["wall_s"] / b["wall_s"] for a, b in zip(runs[0::2], runs[1::2], strict=True)]
    cpu1 = statistics.median(r["cluster_cpu_s"] for r in runs if r["nodes"] == 1)
    cpu2 = statistics.median(r["cluster_cpu_s"] for r in runs if r["nodes"] == 2)
    print(f"median wall: 1 node {med[1]:.1f} s, 2 nodes {med[2]:.1f} s; speed-up {med[1] / med[2]:.2f}x "
          f"(per pair {', '.join(f'{p:.2f}' for p in pairs)}); median cluster CPU {cpu1:.1f} / {cpu2:.1f} s; "
          f"outputs identical in {sum(r['same_as_first'] for r in runs)} of {len(runs)} runs")
    if args.json:
        args.json.write_text(json.dumps({"cpu": cpu, "config": str(args.config),
                                         "node_cpus": args.node_cpus, "runs": runs}, indent=1))
    shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
