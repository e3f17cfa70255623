"""Side by side with mujoco.sysid: on MuJoCo robots with drawn parameters (truth known), how do
``mujoco.sysid`` fitting the MuJoCo model itself and ``echinus calibrate`` fitting echinus's model compare
in recovery error, interval coverage, held-out prediction error and time? (docs/calibration.md, "Side by
side with mujoco.sysid").

    nice python studies/sysid_compare.py --first 5000 --count 5 [--out DIR] [--work DIR]

Per robot K (``draw_prototype(K)``: mu_s, k_n with c_n at the same restitution, 12 leg gains; its
placement draw is used as the IMU's yaw misalignment; the IMU drifts at the nominal rate) a MuJoCo plant
is built with those values (the contact through echinus's MJCF mapping, which sets MuJoCo's solref so
that its normal stiffness is k_n; the gains on the velocity servos' ``gainprm``), and three closed-loop S
runs are recorded on it (deployments 1, 2: the fit; 3: held out). Both fits see the same windows
(``calibration.logs``, screened at the nominal model as ``calibrate`` screens them), the same measured
window starts and the same residual (``calibration.problem``: attitude change and camera path change):

- (a) ``mujoco.sysid``: ``sysid.Parameter`` bounds, ``sysid.optimize`` (MuJoCo's bounded Gauss-Newton /
  Levenberg-Marquardt, ``mujoco.minimize``, quadratic loss), every window of every finite-difference
  column rolled out at once by ``mujoco.rollout``, intervals by ``sysid.calculate_intervals``;
- (b) ``echinus calibrate`` (``calibration.report.calibrate``) on echinus's model, as
  ``studies/calibration_mujoco.py`` uses it.

Writes ``compare.json`` (every number) and ``compare.md`` (the tables) into ``--out`` (default
``docs/results/sysid_compare/``); the runs and the echinus fits go under ``--work`` (default
``out/sysid_compare``). Seeds: prototype robots 5000- and deployments 1-3 are this study's own (the split
``other`` of the seed rule); nothing is tuned on them. Needs ``pip install 'echinus[sysid]'``.
"""

from __future__ import annotations

import argparse
import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.calibration.logs import choose_windows, integrate_legs, load_run
from echinus.calibration.problem import Params, Problem, _qz, _rest_height, param_names, value_of
from echinus.calibration.report import calibrate, prediction_error
from echinus.control.loop import run_closed_loop
from echinus.control.routes import Route
from echinus.control.sensors import SensorConfig
from echinus.eval.runs import RunConfig, write_run
from echinus.eval.scoring import score_run
from echinus.model.contact import ContactParams
from echinus.model.robot import RobotSpec
from echinus.sim.faults import Faults, YawMisalignment
from echinus.sim.plants import draw_prototype
from echinus.util import files
from echinus.util.quat import quat_mul

RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results" / "sysid_compare"  # the default --out


SPEC = RobotSpec.paper12()


C0 = ContactParams()


# x = theta / (100 STEP): mujoco.minimize's finite-difference step eps * max(1, |x|) with eps = 0.01 is then
# echinus's own step (calibration.fit.STEP) wherever |x| < 1, and the bounds are echinus's (fit.BOUND)
EPS = 0.01


def _kind(name: str) -> str:
    return "gain" if name.startswith("leg_gain") else name


def _scales(names: list[str]) -> NDArray[np.float64]:
    from echinus.calibration.fit import STEP

    return np.array([100.0 * STEP[_kind(k)] for k in names])


# ------------------------------------------------------------------------------------ the truth and the plant
def truth_of(k: int) -> Params:
    """Robot K: the prototype prior's mu_s, k_n and gains; its placement draw as the IMU's yaw
    misalignment; the nominal IMU drift."""
    d = draw_prototype(SPEC, C0, k)
    return Params(d.mu_s, d.k_n, np.asarray(d.leg_gains), d.yaw_offset_rad, SensorConfig().imu_yaw_drift)


def mujoco_model(p: Params, robot: RobotSpec = SPEC, dt: float = 1e-3) -> Any:
    """The MuJoCo model of echinus's MJCF (sim.mjcf) for the physical values of ``p``: the contact mapped
    one to one (``p.contact``: k_n with c_n at the same restitution, mu_s), each leg's velocity servo
    gain times its leg gain (force = kv (g u - qdot): the leg runs at g u when unloaded)."""
    import mujoco

    from echinus.model.terrain import Terrain
    from echinus.sim.mjcf import mjcf_string

    m = mujoco.MjModel.from_xml_string(mjcf_string(robot, Terrain.flat(), p.contact(C0), dt))
    m.actuator_gainprm[:, 0] *= np.asarray(p.gains)
    return m


def record(work: Path, k: int, seed: int, truth: Params, timeout: float, path: str = "s") -> Path:
    """A closed-loop run of robot ``k`` on MuJoCo, written as ``echinus run`` writes it. The summary's
    [contact] is the nominal one (what calibrate starts from), never the truth."""
    from echinus.sim.plants import make_plant

    d = work / "runs" / f"r{k}_{path}_s{seed}"
    if (d / "summary.json").is_file():
        return d
    cfg = RunConfig(controller="closed", plant="mujoco", seed=seed, path=Route.preset(path), timeout=timeout,
                    faults=Faults([YawMisalignment(truth.yaw0)]))
    plant = make_plant("mujoco", SPEC, None, truth.contact(C0), cfg.dt, seed)
    plant.model.actuator_gainprm[:, 0] *= truth.gains
    run = run_closed_loop(plant, cfg.make_controller(), cfg.sensors, cfg.timeout_s, seed, fast=True,
                          faults=cfg.faults)
    extra = {"truth": {"mu_s": truth.mu_s, "k_n": truth.k_n, "leg_gains": truth.gains.tolist(),
                       "imu_yaw_offset": truth.yaw0, "imu_yaw_rate": truth.yaw_rate}}
    write_run(d, cfg, run, score_run(run, cfg.path, SPEC), extra, html=False, plot=False)
    return d


# ------------------------------------------------------------------------------------ the problem on MuJoCo
class MujocoProblem(Problem):
    """calibration.problem.Problem with MuJoCo behind ``simulate``: the same windows, measured starts
    (yaw terms, integrated legs, rest height), settling and samples, so ``residuals``,
    ``start_sensitive`` and ``report.prediction_error`` are calibrate's own, on the MuJoCo model."""

    nthread: int = 2
    chunk: int = 64  # rollouts held in memory at once (each keeps its full state at every step)
    rollouts: int = 0  # windows simulated so far (a cost count)
    # per window (centre, attitude, legs) of the simulator's own record: ``--true-start`` (what a fit on
    # simulated data can use, as sysid's SystemTrajectory.split does; no robot has it)
    true_starts: list[tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]] | None = None

    def simulate(self, params: list[Params]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        import mujoco
        import mujoco.rollout as mjr

        from echinus.calibration.problem import SETTLE
        from echinus.sim.mujoco_world import set_state

        W, L = len(self.windows), max(w.length for w in self.windows)
        log0 = self.logs[0]
        steps = int(round(log0.tick / log0.dt))
        settle = int(round(SETTLE / log0.tick)) * steps
        legs = [integrate_legs(self.logs[r], np.array([p.gains for p in params]),
                               [w.start for w in self.windows if w.run == r]) for r in range(len(self.logs))]
        order, seen = [], [0] * len(self.logs)
        for w in self.windows:
            order.append(seen[w.run])
            seen[w.run] += 1
        spec = mujoco.mjtState.mjSTATE_FULLPHYSICS.value
        s = self.robot.leg_speed
        models, states, ctrls = [], [], []
        for i, p in enumerate(params):
            m = mujoco_model(p, self.robot, log0.dt)
            d = mujoco.MjData(m)
            for j, w in enumerate(self.windows):
                log = self.logs[w.run]
                q_imu, xy = self.starts[j]
                q = quat_mul(_qz(-(p.yaw0 + p.yaw_rate * w.start * log.tick)), q_imu)
                lg = legs[w.run][i, order[j]]
                c = (xy[0], xy[1], _rest_height(self.robot, q, lg, self.ground[j], p.k_n))
                if self.true_starts is not None:
                    c, q, lg = self.true_starts[j]
                mujoco.mj_resetData(m, d)
                set_state(m, d, self.robot, c, q, lg)
                x0 = np.empty(mujoco.mj_stateSize(m, spec))
                mujoco.mj_getState(m, d, x0, spec)
                u = np.zeros((settle + L * steps, self.n))
                u[settle:settle + w.length * steps] = np.repeat(
                    np.clip(log.commands[w.start:w.start + w.length], -s, s), steps, axis=0)
                models.append(m)
                states.append(x0)
                ctrls.append(u)
        # state after the settling, then after each tick (rollout row r = the state after r + 1 steps)
        rows = np.concatenate([[settle - 1], settle + steps * np.arange(1, L + 1) - 1])
        pos, ori = np.empty((len(models), L + 1, 3)), np.empty((len(models), L + 1, 4))
        datas = [mujoco.MjData(models[0]) for _ in range(self.nthread)]
        for a in range(0, len(models), self.chunk):
            b = min(a + self.chunk, len(models))
            st, _ = mjr.rollout(models[a:b], datas, np.array(states[a:b]), np.array(ctrls[a:b]))
            pos[a:b] = st[:, rows, 1:4]  # FULLPHYSICS: time, qpos = (centre, quaternion, legs), ...
            ori[a:b] = st[:, rows, 4:8]
        self.rollouts += len(models)
        return pos.reshape(len(params), W, L + 1, 3), ori.reshape(len(params), W, L + 1, 4)


def true_starts(dirs: list[Path], windows: list[Any]) -> list[tuple[Any, Any, Any]]:
    """The simulator's own centre, attitude and leg lengths at each window's first row (trajectory.csv's
    true-state columns, which calibrate never reads)."""
    import csv

    tables = []
    for d in dirs:
        rows = list(csv.reader((d / "trajectory.csv").read_text().splitlines()))
        head = rows[0]
        cols = [head.index(h) for h in head if h.split(" ")[0] in
                [f"pos_{i}" for i in range(3)] + [f"quat_{i}" for i in range(4)] + [f"leg_{i}" for i in range(12)]]
        tables.append(np.array([[float(r[c]) for c in cols] for r in rows[1:]]))
    out = []
    for w in windows:
        x = tables[w.run][w.start]
        legs = np.clip(x[7:], SPEC.leg_length_min, SPEC.leg_length_max)  # the CSV's rounding can step past a stop
        out.append((x[0:3], x[3:7] / np.linalg.norm(x[3:7]), legs))
    return out


# ------------------------------------------------------------------------------------ fit (a): mujoco.sysid
def sysid_fit(pb: MujocoProblem, max_iters: int = 4, start: Params | None = None,
              free: list[str] | None = None, hold: Params | None = None, mu_factor: float = 10.0) -> dict[str, Any]:
    """Fit ``free`` (default: mu_s, k_n, the gains, the yaw terms) on the MuJoCo model with mujoco.sysid;
    the others at ``hold`` (default nominal). Returns the fitted Params, 95 % intervals (physical), cost
    at the start and the fit, the residual count, time. ``mu_factor``: mujoco.minimize's factor on its
    regulariser after a step that does not reduce the cost (default there 10^0.1: on this residual, where
    contact makes the cost rough at small steps, that took up to 40 evaluations per iteration)."""
    from mujoco import minimize as mjmin
    from mujoco import sysid

    n = pb.n
    all_names = param_names(n)
    names = free if free is not None else all_names
    base = hold if hold is not None else Params(C0.mu_s, C0.k_n, np.ones(n), 0.0, 0.0)
    th_base = _theta(base, all_names)
    idx = [all_names.index(k) for k in names]
    sc = _scales(names)
    from echinus.calibration.fit import BOUND

    params = sysid.ParameterDict()
    x0 = (_theta(start, all_names)[idx] if start is not None else th_base[idx]) / sc
    for k, x, c in zip(names, x0, sc, strict=True):
        b = BOUND[_kind(k)] / c
        params.add(sysid.Parameter(k, nominal=float(x), min_value=-b, max_value=b))

    def decode(x: NDArray[np.float64]) -> Params:
        th = th_base.copy()
        th[idx] = x * sc
        return _params(th, n)

    def residual_fn(x: NDArray[np.float64], _p: Any) -> tuple[list[NDArray[np.float64]], None, None]:
        cols = x.reshape(len(names), -1)
        r = pb.residuals([decode(cols[:, i]) for i in range(cols.shape[1])])
        return [r.T if x.ndim > 1 else r[0]], None, None

    t0, c0 = time.perf_counter(), time.process_time()
    r0 = residual_fn(params.as_vector(), params)[0][0]
    opt, _ = sysid.optimize(params, residual_fn, optimizer="mujoco", verbose=False, max_iters=max_iters, eps=EPS,
                             mu_factor=mu_factor)
    xs = opt.as_vector()
    rs = residual_fn(xs, opt)[0][0]
    lo, hi = opt.get_bounds()
    J = mjmin.jacobian_fd(residual=lambda x: residual_fn(x, opt)[0][0], x=xs.reshape(-1, 1),
                          r=rs.reshape(-1, 1), eps=EPS, n_res=0, bounds=[lo.reshape(-1, 1), hi.reshape(-1, 1)])[0]
    _, half = sysid.calculate_intervals([rs], np.asarray(J))
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    fit = decode(xs)
    ci = {}
    for k, x, h, c in zip(names, xs, half, sc, strict=True):
        ci[k] = (_physical(k, (x - h) * c), _physical(k, (x + h) * c))
    return {"params": fit, "names": names, "ci": ci, "cost0": 0.5 * float(r0 @ r0), "cost": 0.5 * float(rs @ rs),
            "residuals": int(len(rs)), "wall_s": wall, "cpu_s": cpu}


def _theta(p: Params, names: list[str]) -> NDArray[np.float64]:
    th = np.zeros(len(names))
    for i, k in enumerate(names):
        val = value_of(p, k)
        th[i] = (math.log(val / {"mu_s": C0.mu_s, "k_n": C0.k_n}[k]) if k in ("mu_s", "k_n")
                 else val - 1.0 if k.startswith("leg_gain") else val)
    return th


def _params(th: NDArray[np.float64], n: int) -> Params:
    return Params(C0.mu_s * math.exp(th[0]), C0.k_n * math.exp(th[1]), 1.0 + th[2:2 + n], float(th[2 + n]),
                  float(th[3 + n]))


def _physical(name: str, th: float) -> float:
    if name in ("mu_s", "k_n"):
        return {"mu_s": C0.mu_s, "k_n": C0.k_n}[name] * math.exp(th)
    return 1.0 + th if name.startswith("leg_gain") else th


# ------------------------------------------------------------------------------------ the comparison
def screened(logs: list[Any], per_run: int, window_s: float = 2.0) -> list[Any]:
    """calibrate's windows: chosen per run, then those whose nominal outcome flips with the start's
    error dropped (unless fewer than 3 would remain)."""
    pb = Problem(logs, choose_windows(logs, window_s, per_run), C0)
    flip = pb.start_sensitive(Params(C0.mu_s, C0.k_n, np.ones(pb.n), 0.0, 0.0))
    keep = [w for w, f in zip(pb.windows, flip, strict=True) if not f]
    return keep if len(keep) >= 3 else pb.windows


def robot_row(k: int, work: Path, per_run: int, iterations: int, sysid_iters: int, timeout: float,
              threads: int) -> dict[str, Any]:
    truth = truth_of(k)
    t0 = time.perf_counter()
    dirs = [record(work, k, s, truth, timeout) for s in (1, 2, 3)]
    rec_s = time.perf_counter() - t0
    logs = [load_run(d) for d in dirs[:2]]
    wins = screened(logs, per_run)
    n = SPEC.n_legs
    names = param_names(n)
    nominal = Params(C0.mu_s, C0.k_n, np.ones(n), 0.0, 0.0)

    # (b) echinus calibrate, on echinus's model
    la, t0, c0 = os.getloadavg()[0], time.perf_counter(), time.process_time()
    res, _ = calibrate(list(dirs[:2]), work / f"r{k}_echinus", per_run=per_run, max_iter=iterations, threads=threads,
                       progress=False)
    ech = {"wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0, "load": [la, os.getloadavg()[0]],
           "cost0": res.cost0, "cost": res.cost, "evaluations": res.evaluations,
           "parameters": {q: {"value": value_of(res.params, q), "ci95": list(res.ci[q])} for q in names}}

    # (a) mujoco.sysid, on the MuJoCo model itself
    mp = MujocoProblem(logs, wins, C0, threads)
    mp.nthread = max(1, threads)
    la, t0 = os.getloadavg()[0], time.perf_counter()
    sf = sysid_fit(mp, sysid_iters)
    sy = {"wall_s": sf["wall_s"], "cpu_s": sf["cpu_s"], "load": [la, os.getloadavg()[0]], "cost0": sf["cost0"],
          "cost": sf["cost"], "rollouts": mp.rollouts, "residuals": sf["residuals"],
          "parameters": {q: {"value": value_of(sf["params"], q), "ci95": list(sf["ci"][q])} for q in names}}
    r_truth = mp.residuals([truth])[0]
    sy["cost_truth"] = 0.5 * float(r_truth @ r_truth)
    print(f"robot {k}: {len(wins)} windows; sysid cost {sf['cost0']:.0f} -> {sf['cost']:.0f} (truth "
          f"{sy['cost_truth']:.0f}), {sf['wall_s']:.0f} s; echinus {res.cost0:.0f} -> {res.cost:.0f}, "
          f"{ech['wall_s']:.0f} s", flush=True)

    # held out: deployment 3, its windows screened at nominal (the same for every model)
    hl = [load_run(dirs[2])]
    hw = screened(hl, per_run)
    pe = Problem(hl, hw, C0)
    pm = MujocoProblem(hl, hw, C0)
    pm.nthread = max(1, threads)
    e_nom, e_fit = prediction_error(pe, [nominal, res.params])
    m_nom, m_fit, m_truth = prediction_error(pm, [nominal, sf["params"], truth])
    held = {"windows": len(hw), "echinus_nominal": e_nom, "echinus_calibrated": e_fit, "mujoco_nominal": m_nom,
            "mujoco_sysid": m_fit, "mujoco_truth": m_truth}
    tr = {q: value_of(truth, q) for q in names}
    return {"robot": k, "truth": tr, "windows": len(wins), "record_s": rec_s, "echinus": ech, "sysid": sy,
            "holdout": held}


def diagnose(res: dict[str, Any], work: Path, per_run: int, threads: int) -> dict[str, Any]:
    """Per robot of a finished comparison: the quadratic cost on its fit windows on the MuJoCo model at the
    nominal values, the truth and both fits (echinus's read as MuJoCo parameters), from the measured
    starts (what both fits used) and from the simulator's true ones (``true_starts``): does the data
    prefer the truth at all, and how much of the fits' gain is the starts' error?"""
    out: dict[str, Any] = {}
    n = SPEC.n_legs
    for r in res["rows"]:
        k = r["robot"]
        dirs = [work / "runs" / f"r{k}_s_s{s}" for s in (1, 2)]
        logs = [load_run(d) for d in dirs]
        wins = screened(logs, per_run)
        sets = {"nominal": Params(C0.mu_s, C0.k_n, np.ones(n), 0.0, 0.0), "truth": truth_of(k)}
        for fit in ("sysid", "echinus"):
            p = r[fit]["parameters"]
            sets[fit] = Params(p["mu_s"]["value"], p["k_n"]["value"],
                               np.array([p[f"leg_gain_{i}"]["value"] for i in range(n)]),
                               p["imu_yaw_offset"]["value"], p["imu_yaw_rate"]["value"])
        mp = MujocoProblem(logs, wins, C0, threads)
        mp.nthread = max(1, threads)
        row: dict[str, Any] = {}
        for start in ("measured", "true"):
            mp.true_starts = true_starts(dirs, wins) if start == "true" else None
            R = mp.residuals(list(sets.values()))
            row[start] = {name: 0.5 * float(x @ x) for name, x in zip(sets, R, strict=True)}
        row["residuals"] = int(R.shape[1])
        out[str(k)] = row
        print(f"robot {k}: {row}", flush=True)
    return out


def _err(p: dict[str, Any], q: str, t: float) -> float:
    v = p[q]["value"]
    return (v / t - 1.0) if q in ("mu_s", "k_n") else (v - t)


def _covered(p: dict[str, Any], q: str, t: float) -> bool:
    lo, hi = p[q]["ci95"]
    return bool(lo <= t <= hi)


GROUPS = {"mu_s": ["mu_s"], "k_n": ["k_n"], "leg gains": [f"leg_gain_{i}" for i in range(12)],
          "imu_yaw_offset": ["imu_yaw_offset"], "imu_yaw_rate": ["imu_yaw_rate"]}


def summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for fit in ("echinus", "sysid"):
        s: dict[str, Any] = {}
        for g, qs in GROUPS.items():
            e = [_err(r[fit]["parameters"], q, r["truth"][q]) for r in rows for q in qs]
            c = [_covered(r[fit]["parameters"], q, r["truth"][q]) for r in rows for q in qs]
            s[g] = {"rms_error": float(np.sqrt(np.mean(np.square(e)))), "covered": int(sum(c)), "of": len(c)}
        s["wall_s_mean"] = float(np.mean([r[fit]["wall_s"] for r in rows]))
        s["cpu_s_mean"] = float(np.mean([r[fit]["cpu_s"] for r in rows]))
        out[fit] = s
    h = {}
    for m in ("echinus_nominal", "echinus_calibrated", "mujoco_nominal", "mujoco_sysid", "mujoco_truth"):
        h[m] = {"attitude_rms_deg": float(np.sqrt(np.mean([r["holdout"][m]["attitude_rms_deg"] ** 2 for r in rows]))),
                "position_rms_cm": 100 * float(np.sqrt(np.mean([r["holdout"][m]["position_rms_m"] ** 2
                                                                for r in rows])))}
    out["holdout"] = h
    return out


def _fmt(q: str, v: float) -> str:
    if q == "k_n":
        return f"{v:.0f}"
    if q == "imu_yaw_offset":
        return f"{math.degrees(v):+.2f} deg"
    if q == "imu_yaw_rate":
        return f"{v:+.2e}"
    return f"{v:.4f}"


def report(res: dict[str, Any]) -> str:
    rows, s = res["rows"], res["summary"]
    L = ["# mujoco.sysid (MuJoCo model) vs echinus calibrate (echinus model), on MuJoCo robots with drawn "
         "parameters", "", f"{len(rows)} robots ({res['first']}-{res['first'] + len(rows) - 1}); "
         f"{res['cpu']}; load {res['load_start']:.1f} at the start, {res['load_end']:.1f} at the end.", "",
         "## Per robot (value [95 % interval]; error vs truth)", ""]
    for r in rows:
        L += [f"### robot {r['robot']}: {r['windows']} fit windows, held-out {r['holdout']['windows']}", "",
              "| parameter | truth | mujoco.sysid | echinus calibrate |", "|---|---|---|---|"]
        for q in ("mu_s", "k_n", "imu_yaw_offset", "imu_yaw_rate"):
            cells = []
            for fit in ("sysid", "echinus"):
                p = r[fit]["parameters"][q]
                cells.append(f"{_fmt(q, p['value'])} [{_fmt(q, p['ci95'][0])}, {_fmt(q, p['ci95'][1])}]"
                             + ("" if _covered(r[fit]["parameters"], q, r["truth"][q]) else " (truth outside)"))
            L.append(f"| {q} | {_fmt(q, r['truth'][q])} | " + " | ".join(cells) + " |")
        g = GROUPS["leg gains"]
        cells = []
        for fit in ("sysid", "echinus"):
            e = [_err(r[fit]["parameters"], q, r["truth"][q]) for q in g]
            c = sum(_covered(r[fit]["parameters"], q, r["truth"][q]) for q in g)
            cells.append(f"RMS error {100 * math.sqrt(np.mean(np.square(e))):.2f} %, {c}/12 covered")
        e0 = [1.0 - r["truth"][q] for q in g]
        L.append(f"| leg gains | RMS off 1: {100 * math.sqrt(np.mean(np.square(e0))):.2f} % | "
                 + " | ".join(cells) + " |")
        sy, ec = r["sysid"], r["echinus"]
        L += [f"| cost start -> fit | | {sy['cost0']:.0f} -> {sy['cost']:.0f} (truth {sy['cost_truth']:.0f}; "
              f"quadratic) | {ec['cost0']:.0f} -> {ec['cost']:.0f} (soft-L1) |",
              f"| wall / CPU [s] | | {sy['wall_s']:.0f} / {sy['cpu_s']:.0f} ({sy['rollouts']} window rollouts) | "
              f"{ec['wall_s']:.0f} / {ec['cpu_s']:.0f} |", ""]
    L += ["## Summary over robots", "",
          "| | mujoco.sysid: RMS error, covered | echinus calibrate: RMS error, covered |", "|---|---|---|"]
    for g in GROUPS:
        cells = []
        for fit in ("sysid", "echinus"):
            x = s[fit][g]
            e = x["rms_error"]
            es = (f"{100 * e:.2f} %" if g in ("mu_s", "k_n", "leg gains") else
                  f"{math.degrees(e):.2f} deg" if g == "imu_yaw_offset" else f"{e:.2e} rad/s")
            cells.append(f"{es}, {x['covered']}/{x['of']}")
        L.append(f"| {g} | " + " | ".join(cells) + " |")
    L.append(f"| wall / CPU per fit [s] | {s['sysid']['wall_s_mean']:.0f} / {s['sysid']['cpu_s_mean']:.0f} | "
             f"{s['echinus']['wall_s_mean']:.0f} / {s['echinus']['cpu_s_mean']:.0f} |")
    L += ["", "## Held-out run (deployment 3): window-end error, RMS over windows then robots", "",
          "| model | attitude [deg] | position [cm] |", "|---|---|---|"]
    for m, x in s["holdout"].items():
        L.append(f"| {m} | {x['attitude_rms_deg']:.2f} | {x['position_rms_cm']:.2f} |")
    L += ["", f"Wall time {res['wall_s']:.0f} s.", ""]
    return "\n".join(L)


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return ""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--first", type=int, default=5000, help="first robot K (draw_prototype)")
    ap.add_argument("--count", type=int, default=5)
    ap.add_argument("--windows", type=int, default=8, help="windows per run (before the screen)")
    ap.add_argument("--iterations", type=int, default=8, help="echinus calibrate --iterations")
    ap.add_argument("--sysid-iterations", type=int, default=4, help="mujoco.sysid optimize max_iters")
    ap.add_argument("--timeout", type=float, default=60.0, help="[s] each recorded run")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", default=str(RESULTS))
    ap.add_argument("--work", default="out/sysid_compare", help="runs and echinus fits")
    ap.add_argument("--diagnose", action="store_true", help="after a comparison: the costs of nominal, truth "
                    "and both fits from measured and from true starts (OUT/compare.json -> OUT/diagnose.json)")
    a = ap.parse_args()
    if a.diagnose:
        import json

        res = json.loads((Path(a.out) / "compare.json").read_text())
        files.write_json(Path(a.out) / "diagnose.json", diagnose(res, Path(a.work), a.windows, a.threads))
        return
    import platform

    t0 = time.perf_counter()
    load0 = os.getloadavg()[0]
    out, work = Path(a.out), Path(a.work)
    rows = []
    for k in range(a.first, a.first + a.count):
        rows.append(robot_row(k, work, a.windows, a.iterations, a.sysid_iterations, a.timeout, a.threads))
        res = {"first": a.first, "rows": rows, "summary": summary(rows), "args": vars(a),
               "cpu": f"{_cpu_name() or platform.machine()}, {os.cpu_count()} vCPUs",
               "load_start": load0, "load_end": os.getloadavg()[0], "wall_s": time.perf_counter() - t0}
        files.write_json(out / "compare.json", res)  # after every robot: a cut-short run keeps its rows
        files.write_text(out / "compare.md", report(res))
    print(out / "compare.md")


if __name__ == "__main__":
    main()
