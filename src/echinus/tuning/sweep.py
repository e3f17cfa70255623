"""``echinus sweep SWEEP.toml --out DIR``: closed-loop runs over a grid or random draws of any run
parameter x seeds; one row per trial in ``DIR/results.parquet`` and a figure ``DIR/sweep.png``.

A sweep file (docs/experiments.md, "Sweeps"; examples/sweep-quick.toml)::

    base = "my-run.toml"               # optional: a run file (`echinus run --config`); or a [base] table
    [sweep]
    mode = "grid"                      # grid (every combination) | random (draws from [sweep.random])
    seeds = 3                          # 0, 1, 2 | [4, 7] | {split = "validation", n = 5, purpose = "tune"}
    stuck_time = 30.0                  # [s] no 5 cm of progress for this long ends a trial as "stuck"
    mcap = false                       # true: each computed trial also as DIR/mcap/<trial_id>.mcap (Foxglove)
    [sweep.grid]                       # dotted keys into the run config
    "gait.alpha_deg" = [20.0, 30.0]
    "terrain.kind" = ["slope", "steps"]  # a benchmark family (echinus.model.terrain_gen), seeded by run.seed

Resumable: a trial's identity is a hash of its resolved run config (base + parameters + seed).
Finished trials are committed in small parquet parts (``DIR/parts/``, each written atomically) at
least every 2 s and on Ctrl-C / SIGTERM; run the same command again and only the trials without a
row are computed. At the end every part is merged into ``results.parquet``.

MCAP on request (``[sweep] mcap = true`` or ``echinus sweep --mcap``): every trial computed by that
invocation also writes its run (the folder ``echinus run`` would write) as ``DIR/mcap/<trial_id>.mcap``
(echinus.hw.mcap_log, needs ``echinus[logs]``), by the worker that ran it, atomically; its row's
``trial_id`` names the file. Trials already done are not re-run for it. On Ray with a cluster, each
file lands on the machine that ran the trial (give DIR on a shared file system).
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import signal
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from echinus.tuning.sweep_spec import SweepSpec, _seeds  # noqa: F401 - _seeds: tests/test_seeds.py imports it here
from echinus.util import files
from echinus.util import validation as v

RESULT_COLUMNS = {"trial_id": "string", "seed": "int64", "outcome": "string", "completion": "float64",
                  "duration_s": "float64", "mean_cross_track_m": "float64", "speed_m_s": "float64",
                  "wall_s": "float64", "run_id": "string", "error": "string"}


# ============================================================================ trials
def expand(spec: SweepSpec) -> list[dict[str, Any]]:
    """Every trial: {"params": {dotted key: value}, "seed": s, "id": hash of the resolved config}."""
    keys = list(spec.axes)
    combos: list[dict[str, Any]] = []
    if spec.mode == "grid":
        import itertools

        combos = [dict(zip(keys, c, strict=True)) for c in itertools.product(*(spec.axes[k] for k in keys))]
    else:
        rng = np.random.default_rng([0x5357, spec.random_seed])  # every draw from the recorded random_seed
        for _ in range(spec.draws):
            combos.append({k: _draw(rng, spec.axes[k]) for k in keys})
    out = []
    for c in combos:
        for s in spec.seeds:
            out.append({"params": c, "seed": s, "id": trial_id(spec, c, s)})
    return out


def _draw(rng: np.random.Generator, d: dict[str, Any]) -> Any:
    kind, a = next(iter(d.items()))
    if kind == "uniform":
        return float(rng.uniform(a[0], a[1]))
    if kind == "loguniform":
        return float(math.exp(rng.uniform(math.log(a[0]), math.log(a[1]))))
    if kind == "int":
        return int(rng.integers(int(a[0]), int(a[1]) + 1))
    return a[int(rng.integers(0, len(a)))]


def resolve(base: dict[str, Any], params: dict[str, Any], seed: int) -> dict[str, Any]:
    """The run config (nested tables) of one trial: the base with each dotted key set, run.seed = seed."""
    data = copy.deepcopy(base)
    for k, val in {**params, "run.seed": seed}.items():
        node = data
        *head, last = k.split(".")
        for h in head:
            node = node.setdefault(h, {})
            if not isinstance(node, dict):
                raise v.ConfigError(f"sweep key {k!r}: {h!r} is not a table in the run config")
        node[last] = val
    return data


def trial_id(spec: SweepSpec, params: dict[str, Any], seed: int) -> str:
    cfg = resolve(spec.base, params, seed)
    text = json.dumps({"config": cfg, "stuck_time": spec.stuck_time}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def _build(data: dict[str, Any]) -> Any:
    """A RunConfig from a resolved config; ``terrain.kind`` names a benchmark family."""
    from echinus.eval.runs import RunConfig
    from echinus.model.terrain_gen import generate

    data = copy.deepcopy(data)
    ter = data.get("terrain")
    kind = ter.pop("kind", None) if isinstance(ter, dict) else None
    if kind is None:
        return RunConfig.from_dict(data)
    cfg = RunConfig.from_dict({k: x for k, x in data.items() if k != "terrain"})
    try:  # the rest of the table overrides the family's ranges
        cfg.terrain = generate(str(kind), cfg.seed, **(ter or {})).terrain
    except TypeError as e:  # an argument the family does not take: a key's name, as a typo is
        err = v.UnknownKeyError if "unexpected keyword" in str(e) else v.ConfigError
        raise err(f"terrain.kind = {kind!r}: {e}") from None
    return cfg


def run_trial(job: tuple[Any, ...]) -> dict[str, Any]:
    """One trial (in a worker): the closed loop (control.loop.run_closed_loop) on the configured plant,
    ended early as "stuck" like experiment 5. Returns its result row. ``job``: (resolved config,
    stuck_time, trial id, run id[, MCAP folder or None]); with an MCAP folder the run is also written
    there as ``<trial id>.mcap``."""
    from echinus.control.loop import run_closed_loop
    from echinus.eval.scoring import score_run
    from echinus.sim.world import SimulationError

    data, stuck_time, tid, run_id, *rest = job
    mcap_dir = rest[0] if rest else None
    t0 = time.perf_counter()
    row: dict[str, Any] = {"trial_id": tid, "seed": int(data["run"]["seed"]), "run_id": run_id, "error": None,
                           "completion": 0.0, "duration_s": math.nan, "mean_cross_track_m": math.nan,
                           "speed_m_s": math.nan}
    try:
        cfg = _build(data)
    except v.ConfigError as e:  # e.g. alpha >= beta in a grid: a row that says why, not an abort
        return {**row, "outcome": "invalid", "error": str(e), "wall_s": time.perf_counter() - t0}
    plant, ctl = cfg.make_plant(), cfg.make_controller()
    watch = {"t": 0.0, "s": 0.0}

    def stuck(_plant: Any, t: float) -> str | None:
        s = ctl.tracker.progress
        if s > watch["s"] + 0.05:
            watch["t"], watch["s"] = t, s
        elif stuck_time is not None and t - watch["t"] > stuck_time:
            return "stuck"
        return None

    try:
        run = run_closed_loop(plant, ctl, cfg.sensors.scaled(getattr(plant, "noise_scale", 1.0)), cfg.timeout_s,
                              cfg.seed, fast=cfg.fast, disturbance=stuck)
    except SimulationError as e:
        return {**row, "outcome": "diverged", "error": str(e), "wall_s": time.perf_counter() - t0}
    sc = score_run(run, cfg.path, cfg.robot)
    if mcap_dir is not None:
        trial_mcap(FsPath(mcap_dir) / f"{tid}.mcap", cfg, run, sc, {"sweep_trial_id": tid, "sweep_run_id": run_id})
    speed = sc.completion * cfg.path.length / sc.duration if sc.duration > 0 else math.nan
    return {**row, "outcome": sc.outcome, "completion": sc.completion, "duration_s": sc.duration,
            "mean_cross_track_m": sc.mean_cross_track, "speed_m_s": speed, "wall_s": time.perf_counter() - t0}


def trial_mcap(dest: FsPath, cfg: Any, run: Any, score: Any, extra: dict[str, Any]) -> FsPath:
    """A trial's run as MCAP: the run folder ``echinus run`` writes (eval.runs.write_run, no figures),
    made in a temporary folder and converted by hw.mcap_log.write_mcap (atomic) to ``dest``."""
    import tempfile

    from echinus.eval.runs import write_run
    from echinus.hw.mcap_log import write_mcap

    with tempfile.TemporaryDirectory(prefix=".echinus-trial-") as tmp:
        write_run(FsPath(tmp) / "run", cfg, run, score, extra, html=False, plot=False)
        return write_mcap(FsPath(tmp) / "run", dest)


# ============================================================================ storage
def _schema(spec: SweepSpec, trials: list[dict[str, Any]]) -> Any:
    import pyarrow as pa

    cols = []
    for k in spec.axes:
        vals = [t["params"][k] for t in trials]
        num = all(isinstance(x, int | float) and not isinstance(x, bool) for x in vals)
        cols.append((k, pa.float64() if num else pa.string()))
    cols += [(k, getattr(pa, t)()) for k, t in RESULT_COLUMNS.items()]
    return pa.schema(cols)


def _column_values(schema: Any, params: dict[str, Any]) -> dict[str, Any]:
    """A trial's parameters as its row holds them: text in a string column (an axis of mixed types)."""
    import pyarrow as pa

    return {k: (str(x) if schema.field(k).type == pa.string() and not isinstance(x, str) else x)
            for k, x in params.items()}


def _read_done(out: FsPath) -> Any:
    """Every committed row (results.parquet and the parts not yet merged), one per trial id."""
    import pyarrow as pa

    tables = [files.read_parquet(p, "sweep results file") for p in [out / "results.parquet",
                                                                     *sorted((out / "parts").glob("*.parquet"))]
              if p.is_file()]
    if not tables:
        return None
    t = pa.concat_tables(tables, promote_options="default")
    _, first = np.unique(np.asarray(t.column("trial_id").to_pylist(), dtype=object), return_index=True)
    return t.take(np.sort(first))


def _commit(out: FsPath, schema: Any, rows: list[dict[str, Any]]) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    if rows:
        t = pa.Table.from_pylist(rows, schema=schema)
        files.write_with(out / "parts" / f"part-{time.time_ns()}-{uuid.uuid4().hex[:6]}.parquet",
                         lambda p: pq.write_table(t, p))


@dataclass
class SweepStats:
    """What one invocation did: trials in the sweep, already done before it, computed by it."""

    total: int
    already_done: int
    computed: int
    wall_s: float
    complete: bool
    results: FsPath
    figure: FsPath | None = None
    invalid: int = 0  # rows of this sweep whose config was refused (outcome "invalid")
    reasons: dict[str, int] = field(default_factory=dict)  # their errors, with counts

    @property
    def trials_per_s(self) -> float:
        return self.computed / self.wall_s if self.wall_s > 0 else math.nan


def run_sweep(spec: SweepSpec, out: str | FsPath, executor: str = "local", jobs: int | None = None,
              address: str | None = None, limit: int | None = None, progress: bool = False,
              mcap: bool | None = None) -> SweepStats:
    """Run every trial of ``spec`` not yet in ``out`` (at most ``limit`` of them), commit as they finish,
    then merge and plot when all are done. ``mcap`` (default: the sweep file's ``[sweep] mcap``): each
    computed trial also as ``out/mcap/<trial_id>.mcap``."""
    import pyarrow.parquet as pq

    from echinus.tuning.executors import check_jobs, make_executor

    if limit is not None:
        limit = v.integer(limit, "--limit", 0, None)
    check_jobs(executor, jobs, address)
    out = files.check_out_dir(out, outputs=("results.parquet", "sweep.png"))
    trials = expand(spec)
    check_keys(spec, trials)
    (out / "parts").mkdir(parents=True, exist_ok=True)
    schema = _schema(spec, trials)
    done = _read_done(out)
    have = set(done.column("trial_id").to_pylist()) if done is not None else set()
    missing = [t for t in trials if t["id"] not in have]
    todo = missing[:limit] if limit is not None else missing
    run_id = uuid.uuid4().hex[:12]
    mcap_dir: str | None = None
    if (spec.mcap if mcap is None else mcap):
        try:
            import mcap as _mcap  # noqa: F401 - refused now, not in every worker
        except ImportError:
            raise v.ConfigError("sweep MCAP logs ([sweep] mcap, --mcap) need the mcap package: "
                                "pip install 'echinus[logs]'") from None
        (out / "mcap").mkdir(exist_ok=True)
        mcap_dir = str((out / "mcap").resolve())
    jobs_ = [(resolve(spec.base, t["params"], t["seed"]), spec.stuck_time, t["id"], run_id, mcap_dir) for t in todo]
    buf: list[dict[str, Any]] = []
    last = time.monotonic()
    t0 = time.perf_counter()
    old = signal.getsignal(signal.SIGTERM)

    def on_term(signum: int, _frame: Any) -> None:
        raise files.Terminated(128 + signum)  # unwinds like Ctrl-C (commit, stop the workers), exit 143

    try:
        signal.signal(signal.SIGTERM, on_term)
    except ValueError:  # not the main thread: no handler, Ctrl-C still commits
        old = None
    from tqdm import tqdm

    try:
        with make_executor(executor, jobs, address) as ex, tqdm(total=len(jobs_), unit="trial",
                                                                 disable=not progress) as bar:
            for i, row in ex.imap_unordered(run_trial, jobs_):
                buf.append({**_column_values(schema, todo[i]["params"]), **row})
                bar.update(1)
                if time.monotonic() - last > 2.0 or len(buf) >= 64:
                    _commit(out, schema, buf)
                    buf, last = [], time.monotonic()
    finally:  # Ctrl-C, SIGTERM or an error: what finished is committed before leaving
        _commit(out, schema, buf)
        if old is not None:
            signal.signal(signal.SIGTERM, old)
    wall = time.perf_counter() - t0
    complete = len(todo) == len(missing)
    res = out / "results.parquet"
    fig = None
    table = _read_done(out)
    if table is not None:
        # Every committed row is kept (also rows of trials an edited sweep file no longer has).
        files.write_with(res, lambda p: pq.write_table(table, p))
        for p in (out / "parts").glob("*.parquet"):  # merged: results.parquet now holds them
            p.unlink()
        if complete:
            ids = {t["id"] for t in trials}
            fig = _figure(spec, [r for r in table.to_pylist() if r["trial_id"] in ids], out / "sweep.png")
    ids = {t["id"] for t in trials}
    bad = [r for r in (table.to_pylist() if table is not None else []) if r["trial_id"] in ids
           and r["outcome"] == "invalid"]
    return SweepStats(len(trials), len(have), len(todo), wall, complete, res, fig, len(bad),
                      _reasons(bad))


def _reasons(rows: list[dict[str, Any]]) -> dict[str, int]:
    """How many invalid rows each distinct error has, most frequent first."""
    from collections import Counter

    return dict(Counter(str(r["error"]) for r in rows).most_common())


def check_keys(spec: SweepSpec, trials: list[dict[str, Any]]) -> None:
    """Before any trial: every swept key must name a key of the run config. The first trial is built;
    an unknown key there (a typo) is the sweep file's error, not a column of invalid rows."""
    if not trials:
        return
    try:
        _build(resolve(spec.base, trials[0]["params"], trials[0]["seed"]))
    except v.UnknownKeyError as e:
        keys = ", ".join(spec.axes) or "(none)"
        raise v.ConfigError(f"{v.where(spec.source, f'sweep.{spec.mode}')}: a swept key is not a key of the run "
                            f"config ({keys}): {e}") from None
    except v.ConfigError:  # a value this combination cannot have: its row says why
        pass


def _figure(spec: SweepSpec, rows: list[dict[str, Any]], path: FsPath) -> FsPath:
    """Success rate and mean speed of the reached trials over the plot's x (and y) parameters."""
    from echinus.tuning.sweep_plot import plot_sweep

    num = [k for k in spec.axes if all(isinstance(r[k], float) for r in rows)]
    x = spec.plot.get("x", num[0] if num else (next(iter(spec.axes)) if spec.axes else "seed"))
    y = spec.plot.get("y", next((k for k in spec.axes if k != x), None))
    files.write_with(path, lambda p: plot_sweep(rows, x, y, p, spec.mode == "grid"))
    return path


__all__ = ["SweepSpec", "SweepStats", "expand", "resolve", "run_sweep", "run_trial", "trial_mcap"]
