"""The experiments of the paper's Sec. 4 (Fig. 8-13), each a function driven by a TOML protocol.

``reproduce(out, ...)`` runs them all and writes ``report.md`` (one section per experiment: what was
run, a table, the figures, the paper's own result beside ours), ``results.json`` (every number in
the tables) and the PNG figures. Trials run in parallel processes (``jobs``); every trial is seeded,
so the same protocol and seeds give the same numbers. docs/experiments.md describes the scoring.
"""

from __future__ import annotations

import multiprocessing as mp
import os
from collections.abc import Callable, Sequence
from pathlib import Path as FsPath
from typing import Any

from echinus.eval.experiments import calibrated, closed_vs_open, mismatch, open_loop
from echinus.eval.experiments.calibrated import exp_calibrated
from echinus.eval.experiments.closed_vs_open import exp_closed_vs_open
from echinus.eval.experiments.common import EXPERIMENTS, TITLES, Context, Section, _fmt, load_protocol
from echinus.eval.experiments.disturbance import exp_disturbance
from echinus.eval.experiments.faults import exp_faults
from echinus.eval.experiments.learned import exp_learned
from echinus.eval.experiments.mismatch import exp_mismatch
from echinus.eval.experiments.obstacle import exp_obstacle
from echinus.eval.experiments.omni import exp_omni
from echinus.eval.experiments.open_loop import exp_open_loop
from echinus.eval.experiments.rough import exp_rough
from echinus.util import cores, files
from echinus.util import validation as v
from echinus.util.meta import __version__

RUNNERS: dict[str, Callable[[Context, dict[str, Any]], Section]] = {
    "omni": exp_omni, "obstacle": exp_obstacle, "open_loop": exp_open_loop, "closed_vs_open": exp_closed_vs_open,
    "rough": exp_rough, "disturbance": exp_disturbance, "mismatch": exp_mismatch, "faults": exp_faults,
    "calibrated": exp_calibrated, "learned": exp_learned,
}
# The generated gaits each experiment deploys: made once, together, before the experiments start.
GAITS: dict[str, Callable[[dict[str, Any]], list[tuple[str, str]]]] = {
    "open_loop": open_loop.gaits, "closed_vs_open": closed_vs_open.gaits, "mismatch": mismatch.gaits,
    "calibrated": calibrated.gaits,
}
# Roughly the most CPU first (the full protocol, docs/results): run concurrently, the longest start first.
LONGEST_FIRST = ("calibrated", "faults", "learned", "rough", "open_loop", "mismatch", "closed_vs_open", "disturbance",
                 "omni", "obstacle")
_CHILD: Context | None = None  # the context a forked experiment worker inherits (gaits included)


def render_report(sections: list[Section], meta: dict[str, Any]) -> str:
    lines = [
        "# echinus: the experiments of Yang et al., Sec. 4, reproduced in simulation", "",
        f"echinus {meta['echinus']}, protocol `{meta['protocol']}`{' (quick)' if meta['quick'] else ''}, "
        f"{meta['workers']} worker(s), {meta['wall_s']:.0f} s wall. Regenerate with `{meta['command']}`.", "",
        "Every number here is in `results.json`. The 'prototype' plant stands in for the real robot: its "
        "friction, contact stiffness, per-leg speeds, initial yaw and sensor noise are drawn per seed "
        "(docs/control.md), so agreement with the paper is about trends, not the paper's exact centimetres.", "",
    ]
    for s in sections:
        lines += [f"## {TITLES[s.name]}", "", s.setup, ""]
        lines += ["| " + " | ".join(s.columns) + " |", "|" + "---|" * len(s.columns)]
        lines += ["| " + " | ".join(_fmt(c) for c in row) + " |" for row in s.rows]
        lines += [""]
        for f in s.figures:
            lines += [f"![{s.name}]({f})", ""]
        lines += [f"**The paper:** {s.paper}", ""]
        if s.notes:
            lines += [s.notes, ""]
    return "\n".join(lines)


def reproduce(out: str | os.PathLike[str], only: Sequence[str] | None = None, trials: int | None = None,
              quick: bool = False, workers: int | None = None, protocol: str | None = None,
              progress: bool = True, gait: str | os.PathLike[str] | None = None) -> dict[str, Any]:
    """Run the experiments and write report.md, results.json and the figures into ``out``. ``gait``: a
    TOML file whose ``[gait]`` table (e.g. ``echinus tune``'s gait.toml) replaces the law's default
    parameters in every closed-loop trial and generated gait."""
    names = list(EXPERIMENTS) if only is None else list(only)
    if not names:
        raise v.ConfigError(f"only = {list(only or [])!r} selects no experiment; allowed: {', '.join(EXPERIMENTS)} "
                            f"(or 1-{len(EXPERIMENTS)}), or leave it out for all")
    for n in names:
        if n not in EXPERIMENTS:
            raise v.ConfigError(f"experiment {n!r} is unknown; allowed: {', '.join(EXPERIMENTS)} "
                                f"(or 1-{len(EXPERIMENTS)})")
    proto = load_protocol(protocol, quick)
    params = None
    if gait is not None:
        from echinus.control.law_files import load_gait

        params = load_gait(gait)
    if trials is not None:
        k = int(v.in_range(trials, "trials", 1, 10_000))
        for key, field_ in (("open_loop", "repeats"), ("closed_vs_open", "repeats"), ("rough", "trials"),
                            ("disturbance", "trials"), ("faults", "seeds"), ("calibrated", "prototypes")):
            proto[key][field_] = k
    workers = v.integer(workers, "jobs", 1, 1024) if workers is not None else cores.available()
    # Checked before any work: a user's folder under an output's name is refused now, not after the run.
    outp = files.check_out_dir(out, outputs=("report.md", "results.json"), folders=OUTPUT_FOLDERS)
    # Everything is written into a staging folder inside ``out`` and moved in at the end (all or nothing).
    with files.staged_dir(outp, folders=OUTPUT_FOLDERS) as stage:
        results = _run_all(stage, names, proto, workers, progress, out, quick, only, trials, protocol, params, gait)
    return results


OUTPUT_FOLDERS = ("calibrated",)  # experiment 9's recorded runs and fits: reproduce owns them


def _one(name: str, p: dict[str, Any], ctx: Context | None = None) -> tuple[Section, float]:
    """One experiment and its wall time [s] (in a worker: the inherited context)."""
    import time

    t = time.perf_counter()
    sec = RUNNERS[name](ctx if ctx is not None else _CHILD, p)  # type: ignore[arg-type]
    return sec, round(time.perf_counter() - t, 2)


def _run_all(stage: FsPath, names: list[str], proto: dict[str, Any], workers: int, progress: bool,
             out: str | os.PathLike[str], quick: bool, only: Sequence[str] | None, trials: int | None,
             protocol: str | None, params: Any = None, gait: Any = None) -> dict[str, Any]:
    import time

    t0 = time.perf_counter()
    ctx = Context(stage, workers, progress, params)
    need = [it for n in names if n in GAITS for it in GAITS[n](proto[n])]
    if need:
        ctx.gaits_for(need, "gaits")
    # side by side needs fork: the workers inherit the context (gaits included) instead of pickling it
    outer = min(workers, len(names)) if "fork" in mp.get_all_start_methods() else 1
    if outer <= 1:
        done = {n: _one(n, proto[n], ctx) for n in names}
    else:  # the experiments side by side, one per worker process, each on workers // outer of its own
        global _CHILD
        from concurrent.futures import ProcessPoolExecutor, as_completed

        _CHILD = Context(stage, max(1, workers // outer), False, params)
        _CHILD.gaits = ctx.gaits
        try:
            with ProcessPoolExecutor(max_workers=outer, mp_context=mp.get_context("fork")) as pool, \
                    ctx.bar(len(names), "experiments") as bar:
                order = sorted(names, key=lambda n: LONGEST_FIRST.index(n) if n in LONGEST_FIRST else -1)
                futs = {pool.submit(_one, n, proto[n]): n for n in order}
                done = {}
                for f in as_completed(futs):
                    done[futs[f]] = f.result()
                    bar.update(1)
        finally:
            _CHILD = None
    sections = [done[n][0] for n in names]
    walls = {n: done[n][1] for n in names}
    cmd = "echinus reproduce --out " + str(out) + (" --quick" if quick else "") + (
        f" --only {','.join(names)}" if only else "") + (f" --trials {trials}" if trials else "") + (
        f" --protocol {protocol}" if protocol else "") + (f" --gait {gait}" if gait else "")
    meta = {"echinus": __version__, "protocol": protocol or "echinus/data/experiments.toml", "quick": quick,
            "workers": workers, "wall_s": time.perf_counter() - t0, "experiment_wall_s": walls, "command": cmd,
            "gait": params.to_dict() if params is not None else "defaults (echinus/data/defaults.toml)"}
    results = {"meta": meta, "protocol": {n: proto[n] for n in names},
               **{s.name: {"columns": s.columns, "rows": s.rows, "numbers": s.numbers} for s in sections}}
    files.write_json(stage / "results.json", results)
    files.write_text(stage / "report.md", render_report(sections, meta))
    return results
