"""The learned policy (docs/learning.md): a leg-speed field on the sphere on top of the gait law, shared by
every leg, and its Python reference (``PolicyLaw``), bit-equal to ``cpp/include/echinus/policy.hpp``.

    p_n = clamp(w_law * law_n / v + gain * (L*_n - l_n) + B_n, -1, 1)
    u_n = v * (M > 0 ? (1 - M) p_n + M law_n / v : p_n),  M = clamp(sum_g sigma_g mix_g, 0, 1)
    L*_n = clamp(0.5 + A_n, 0, 1),  A_n = sum_g sigma_g (a_g . phi(r_n)),  B_n = sum_g sigma_g (b_g . phi(r_n))

r_n: leg n's unit direction in the law's steered heading frame (Eq. 17); law_n: the omnidirectional law's
command (its odometry, drift steering, kicks and escapes run unchanged underneath); l_n: the leg's length
estimate [fraction of the stroke] (its own commands integrated, clipped to the stroke); phi: the 16 real
polynomials of degree <= 3 on the sphere; sigma_g: global signals, "one", "uphill" / "lateral" (the
ground plane through the three lowest estimated feet: sine of its rise along / to the left of the heading),
"stall" (the law's still_time / stall_time, <= 1), "kick" (1 while the law's stall kick or escape runs,
then falling linearly to 0 over ``kick_hold`` seconds) and "turn" (|psi_1 - psi_2| [rad], the tracker's
heading psi low-passed twice in cascade with time constant ``turn_tau``: w x turn_tau in a steady turn at w
rad/s, at most 1/e of a step; less a dead zone ``turn_dead`` [rad], the heading's wander on a straight;
never below 0) and "start" (|psi - psi_r| less a dead zone ``start_dead`` [rad], >= 0, while the time since
reset is below ``start_time``, then 0: the gap between the tracker's heading and the route tangent's heading
psi_r at its progress, which pure pursuit opens when the robot is off the line, ~atan(offset / lookahead)).
M, the law's share by signal, hands the legs back to the law (its recovery): mix = 0 is the field alone.

The reference keeps the parts whose bits matter NumPy-free (``math``, sequential sums in the header's
order); the law underneath is echinus.control.gait's reference, itself bit-equal to gait.hpp.
"""

# Paper: Yang et al., "Contact Mechanics-based Gait Generation and Trajectory Tracking Algorithm for
# Radial-skeleton Robots" (Beihang University, 2022); its Eq., Fig., Table and Sec. numbers are cited here.

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus import _core
from echinus.control.gait import Gait, GaitParams
from echinus.model.robot import RobotSpec
from echinus.util import files
from echinus.util import validation as v

SIGNALS = ("one", "uphill", "lateral", "stall", "kick", "turn", "start")
TURN_SOURCES = ("heading", "route")  # policy.hpp Params::turn_route 0, 1
MAX_SIGNALS = 6  # policy.hpp kMaxSignals
NB = 16  # basis polynomials per field
MAX_LEGS = 64  # policy.hpp kMaxLegs


@dataclass(frozen=True)
class PolicyParams:
    """The policy's numbers: ``signals`` (names from SIGNALS, 1-6), ``w_law``, ``gain`` and the fields
    ``a``, ``b`` (len(signals) x 16 each, row g for signal g), ``mix`` (the law's share, one per signal;
    default 0), ``kick_hold`` [s] (the kick signal's fall after a kick), ``turn_tau`` [s] (the turn signal's
    low-pass; needed > 0 with "turn"), ``turn_dead`` [rad] (its dead zone) and ``turn_source`` (what the turn
    signal low-passes: "heading", the tracker's heading; "route", the heading of the route's tangent at the
    tracker's progress, which the robot's corrections do not move), ``start_time`` [s] (the start signal's
    window from reset; needed > 0 with "start") and ``start_dead`` [rad] (its dead zone on the heading's gap to
    the route): settings, not trained. The law underneath: ``gait``."""

    signals: tuple[str, ...] = ("one", "uphill", "stall")
    w_law: float = 1.0
    gain: float = 0.0
    a: tuple[float, ...] = ()
    b: tuple[float, ...] = ()
    gait: GaitParams = field(default_factory=GaitParams)
    mix: tuple[float, ...] = ()
    kick_hold: float = 0.0
    turn_tau: float = 0.0
    turn_dead: float = 0.0
    turn_source: str = "heading"
    start_time: float = 0.0
    start_dead: float = 0.0

    def __post_init__(self) -> None:
        sig = tuple(self.signals)
        if not 1 <= len(sig) <= MAX_SIGNALS or len(set(sig)) != len(sig) or any(s not in SIGNALS for s in sig):
            raise v.ConfigError(f"policy.signals = {list(sig)!r}: 1 to {MAX_SIGNALS} distinct names of "
                                f"{', '.join(SIGNALS)}")
        object.__setattr__(self, "signals", sig)
        n = NB * len(sig)
        for key in ("a", "b"):
            val = tuple(float(x) for x in getattr(self, key)) or (0.0,) * n
            if len(val) != n or not all(math.isfinite(x) for x in val):
                raise v.ConfigError(f"policy.{key} has {len(val)} values; it needs {n} finite ones "
                                    f"(16 per signal, {len(sig)} signals)")
            object.__setattr__(self, key, val)
        mix = tuple(float(x) for x in self.mix) or (0.0,) * len(sig)
        if len(mix) != len(sig) or not all(math.isfinite(x) for x in mix):
            raise v.ConfigError(f"policy.mix has {len(mix)} values; it needs {len(sig)} finite ones (one per signal)")
        object.__setattr__(self, "mix", mix)
        object.__setattr__(self, "w_law", v.finite(self.w_law, "policy.w_law"))
        object.__setattr__(self, "gain", v.finite(self.gain, "policy.gain"))
        object.__setattr__(self, "kick_hold", v.in_range(self.kick_hold, "policy.kick_hold", 0.0, 3600.0, unit="s"))
        object.__setattr__(self, "turn_tau", v.in_range(self.turn_tau, "policy.turn_tau", 0.0, 3600.0, unit="s"))
        object.__setattr__(self, "turn_dead", v.in_range(self.turn_dead, "policy.turn_dead", 0.0, math.pi,
                                                         unit="rad"))
        if self.turn_source not in TURN_SOURCES:
            raise v.ConfigError(f"policy.turn_source = {self.turn_source!r}: one of {', '.join(TURN_SOURCES)}")
        if "turn" in sig and not self.turn_tau > 0.0:
            raise v.ConfigError(f"policy.turn_tau = {self.turn_tau!r}: the \"turn\" signal needs a low-pass time "
                                "constant in (0, 3600] s")
        object.__setattr__(self, "start_time", v.in_range(self.start_time, "policy.start_time", 0.0, 3600.0,
                                                          unit="s"))
        object.__setattr__(self, "start_dead", v.in_range(self.start_dead, "policy.start_dead", 0.0, math.pi,
                                                          unit="rad"))
        if "start" in sig and not self.start_time > 0.0:
            raise v.ConfigError(f"policy.start_time = {self.start_time!r}: the \"start\" signal needs a window in "
                                "(0, 3600] s")

    @property
    def size(self) -> int:
        """Number of trainable numbers: w_law, gain, a, b, mix."""
        return 2 + (2 * NB + 1) * len(self.signals)

    def blocks(self) -> dict[str, slice]:
        """Where each key's numbers sit in ``vector()``."""
        n, g = NB * len(self.signals), len(self.signals)
        return {"w_law": slice(0, 1), "gain": slice(1, 2), "a": slice(2, 2 + n), "b": slice(2 + n, 2 + 2 * n),
                "mix": slice(2 + 2 * n, 2 + 2 * n + g)}

    def vector(self) -> NDArray[np.float64]:
        return np.array([self.w_law, self.gain, *self.a, *self.b, *self.mix], dtype=np.float64)

    def with_vector(self, x: Any) -> PolicyParams:
        x = [float(t) for t in np.asarray(x, dtype=np.float64).reshape(-1)]
        if len(x) != self.size:
            raise v.ConfigError(f"policy vector has {len(x)} values; this policy has {self.size}")
        n = NB * len(self.signals)
        return PolicyParams(self.signals, x[0], x[1], tuple(x[2:2 + n]), tuple(x[2 + n:2 + 2 * n]), self.gait,
                            tuple(x[2 + 2 * n:]), self.kick_hold, self.turn_tau, self.turn_dead, self.turn_source,
                            self.start_time, self.start_dead)

    def to_dict(self) -> dict[str, Any]:
        return {"policy": {"signals": list(self.signals), "w_law": self.w_law, "gain": self.gain,
                           "a": list(self.a), "b": list(self.b), "mix": list(self.mix),
                           "kick_hold": self.kick_hold,
                           **({"turn_tau": self.turn_tau, "turn_dead": self.turn_dead} if "turn" in self.signals
                              else {}),
                           **({"turn_source": self.turn_source} if self.turn_source != "heading" else {}),
                           **({"start_time": self.start_time, "start_dead": self.start_dead}
                              if "start" in self.signals else {})},
                "gait": self.gait.to_dict()}

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str | None = None) -> PolicyParams:
        v.known_keys(data, {"policy", "gait", "meta"}, "top level", source)
        p = data.get("policy")
        if not isinstance(p, dict):
            raise v.ConfigError(f"{source or '<policy>'}: no [policy] table")
        v.known_keys(p, {"signals", "w_law", "gain", "a", "b", "mix", "kick_hold", "turn_tau",
                         "turn_dead", "turn_source", "start_time", "start_dead"}, "policy", source)
        gait = GaitParams.from_dict(dict(data.get("gait", {})), source)
        try:
            return cls(tuple(p.get("signals", ("one", "uphill", "stall"))), p.get("w_law", 1.0), p.get("gain", 0.0),
                       tuple(p.get("a", ())), tuple(p.get("b", ())), gait, tuple(p.get("mix", ())),
                       p.get("kick_hold", 0.0), p.get("turn_tau", 0.0), p.get("turn_dead", 0.0),
                       p.get("turn_source", "heading"), p.get("start_time", 0.0), p.get("start_dead", 0.0))
        except v.ConfigError as e:
            raise v.ConfigError(f"{source}: {e}" if source else str(e)) from None


def _toml_value(x: Any) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, str):
        return '"' + x.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(x, (list, tuple)):
        return "[" + ", ".join(_toml_value(t) for t in x) + "]"
    if isinstance(x, float):
        return repr(x)  # round-trips exactly
    return str(x)


def save_policy(path: Any, params: PolicyParams, meta: dict[str, Any] | None = None) -> None:
    """Write policy.toml atomically: [policy], [gait] (the law underneath), [meta] (strings / numbers)."""
    d = params.to_dict()
    lines = ["# echinus learned policy (docs/learning.md, docs/formats.md)", "[policy]"]
    lines += [f"{k} = {_toml_value(x)}" for k, x in d["policy"].items()]
    lines += ["", "[gait]"] + [f"{k} = {_toml_value(x)}" for k, x in d["gait"].items()]
    if meta:
        lines += ["", "[meta]"] + [f"{k} = {_toml_value(x)}" for k, x in meta.items()]
    files.write_text(path, "\n".join(lines) + "\n")


def core_policy_params(params: PolicyParams, spec: RobotSpec) -> Any:
    """The C++ ``policy::Params<double>``."""
    from echinus.control.controller import core_gait_params

    idx = [SIGNALS.index(s) for s in params.signals]
    return _core.PolicyParams(core_gait_params(params.gait, spec), params.w_law, params.gain, spec.leg_length_min,
                              spec.leg_length_max - spec.leg_length_min, idx,
                              np.array(params.a, dtype=np.float64), np.array(params.b, dtype=np.float64),
                              list(params.mix), params.kick_hold, params.turn_tau, params.turn_dead,
                              TURN_SOURCES.index(params.turn_source), params.start_time, params.start_dead)


def _wrap_pi(x: float) -> float:
    """policy.hpp wrap_pi(): x in [-pi, pi] (math.fmod is C's fmod, exact)."""
    x = math.fmod(x, 6.283185307179586)
    if x > 3.141592653589793:
        x = x - 6.283185307179586
    elif x < -3.141592653589793:
        x = x + 6.283185307179586
    return x


def basis(r: tuple[float, float, float]) -> list[float]:
    """policy.hpp basis(): the 16 polynomials, written out in the same operation order."""
    x, y, z = r
    return [1.0, x, y, z, x * y, x * z, y * z, x * x - y * y, 3.0 * z * z - 1.0, x * (x * x - 3.0 * y * y),
            y * (3.0 * x * x - y * y), z * (x * x - y * y), x * y * z, x * (5.0 * z * z - 1.0),
            y * (5.0 * z * z - 1.0), z * (5.0 * z * z - 3.0)]


def _mat(q: Any) -> list[float]:
    """gait.hpp quat_matrix, operation for operation."""
    w, x, y, z = (float(t) for t in q)
    out = []
    for a, one in (((y * y + z * z), True), ((x * y - w * z), False), ((x * z + w * y), False),
                   ((x * y + w * z), False), ((x * x + z * z), True), ((y * z - w * x), False),
                   ((x * z - w * y), False), ((y * z + w * x), False), ((x * x + y * y), True)):
        out.append(1.0 - (a + a) if one else a + a)
    return out


class PolicyLaw:
    """The policy for one robot as a controller component, the interface of ``Gait`` (``__call__(q,
    heading, dt)``, ``reset()``, ``state`` = the law's ``GaitState``, ``params`` = the law's)."""

    def __init__(self, spec: RobotSpec, params: PolicyParams) -> None:
        if spec.n_legs > MAX_LEGS:
            raise v.ConfigError(f"the policy runs on at most {MAX_LEGS} legs; this robot has {spec.n_legs}")
        self.spec, self.policy = spec, params
        self.gait = Gait(spec, params.gait)
        self.params = params.gait
        self.dirs = [tuple(float(t) for t in d) for d in spec.leg_directions]
        self.lo = float(spec.leg_length_min)
        self.stroke = float(spec.leg_length_max) - self.lo
        self.reset()

    @property
    def state(self) -> Any:
        return self.gait.state

    def reset(self) -> None:
        self.gait.reset()
        self.length = [self.lo] * self.spec.n_legs
        self.slope = (0.0, 0.0)
        self.since_kick = -1.0
        self.psi_f: list[float] | None = None  # the turn signal's headings low-passed once, twice (State psi_f)
        self.psi_route: float | None = None  # the route's heading at the tracker's progress (State psi_route)
        self.psi_route_h = 0.0  # the same in the heading's frame, for the start signal (State psi_route_h)
        self.time = 0.0  # since reset (State time)

    def route(self, psi: float, psi_h: float | None = None) -> None:
        """policy.hpp set_route(): the route tangent's heading [rad] the turn signal reads with turn_source
        "route", in the camera's frame, and ``psi_h``, the same in the frame of the heading handed to the call
        (the camera's + the yaw alignment; default ``psi``) for the start signal's gap (until the first call
        both signals read 0)."""
        self.psi_route = float(psi)
        self.psi_route_h = float(psi) if psi_h is None else float(psi_h)

    def turn_signal(self, psi: float, dt: float) -> float:
        """policy.hpp turn_signal(): psi_1 follows psi and psi_2 follows psi_1 by dt / turn_tau of the gap; then
        |wrap(psi_1 - psi_2)| less the dead zone (>= 0)."""
        if self.psi_f is None:
            self.psi_f = [_wrap_pi(psi)] * 2
        f = self.psi_f
        tau = self.policy.turn_tau
        k = dt / tau if tau > 0.0 else 1.0
        k = 1.0 if k > 1.0 else k
        f[0] = _wrap_pi(f[0] + k * _wrap_pi(psi - f[0]))
        f[1] = _wrap_pi(f[1] + k * _wrap_pi(f[0] - f[1]))
        d = _wrap_pi(f[0] - f[1])
        e = -d if d < 0.0 else d
        return e - self.policy.turn_dead if e > self.policy.turn_dead else 0.0

    def steered(self, psi: float) -> float:
        g, st = self.params, self.gait.state
        if g.law != "omni":
            return psi
        if g.traverse_grade_deg > 0.0:  # the traverse's offset (gait step 0); the law's ground estimate gets
            for a in range(min(self.spec.n_legs, st.ext.shape[1])):  # the policy's lengths (policy.hpp)
                st.ext[0, a] = self.length[a] - self.lo
            psi = psi + float(st.trav[0])
        c0, s0 = math.cos(psi), math.sin(psi)
        lat = -s0 * float(st.drift[0, 0]) + c0 * float(st.drift[0, 1])
        m = math.radians(g.steer_max_deg)
        corr = -g.drift_gain * lat
        corr = -m if corr < -m else (m if corr > m else corr)
        h = psi + corr
        if float(st.kick_time[0]) > 0.0:
            ang = math.radians(g.escape_angle_deg) if bool(st.escape[0]) else math.radians(g.kick_angle_deg)
            h = h + float(st.sign[0]) * ang
        return h

    def __call__(self, orientation: Any, heading: Any, dt: float) -> NDArray[np.float64]:
        q = np.asarray(orientation, dtype=np.float64).reshape(4)
        psi = float(np.asarray(heading, dtype=np.float64).reshape(-1)[0])
        law = [float(x) for x in np.asarray(self.gait(q, psi, dt)).reshape(-1)]
        p, n = self.policy, self.spec.n_legs
        h = self.steered(psi)
        c, s = math.cos(h), math.sin(h)
        m = _mat(q)
        L = self.length
        lo: list[int] = [-1, -1, -1]
        zl = [0.0, 0.0, 0.0]
        for a, d in enumerate(self.dirs):
            z = L[a] * (m[6] * d[0] + m[7] * d[1] + m[8] * d[2])
            if lo[0] < 0 or z < zl[0]:
                lo, zl = [a, lo[0], lo[1]], [z, zl[0], zl[1]]
            elif lo[1] < 0 or z < zl[1]:
                lo, zl = [lo[0], a, lo[1]], [zl[0], z, zl[1]]
            elif lo[2] < 0 or z < zl[2]:
                lo[2], zl[2] = a, z
        up = side = 0.0
        if lo[2] >= 0:
            f = []
            for e in range(3):
                d, Le = self.dirs[lo[e]], L[lo[e]]
                f.append((Le * (m[0] * d[0] + m[1] * d[1] + m[2] * d[2]),
                          Le * (m[3] * d[0] + m[4] * d[1] + m[5] * d[2]), zl[e]))
            u0, u1, u2 = f[1][0] - f[0][0], f[1][1] - f[0][1], f[1][2] - f[0][2]
            w0, w1, w2 = f[2][0] - f[0][0], f[2][1] - f[0][1], f[2][2] - f[0][2]
            nx, ny, nz = u1 * w2 - u2 * w1, u2 * w0 - u0 * w2, u0 * w1 - u1 * w0
            if nz < 0.0:
                nx, ny, nz = -nx, -ny, -nz
            nn = math.sqrt(nx * nx + ny * ny + nz * nz)
            if nn > 1e-12:
                up = -(c * nx + s * ny) / nn
                side = -(-s * nx + c * ny) / nn
        self.slope = (up, side)
        st = self.gait.state
        still, stall_t = float(st.still_time[0]), self.params.stall_time
        stall = still / stall_t if still < stall_t else 1.0
        kick = 0.0
        if float(st.kick_time[0]) > 0.0:
            kick, self.since_kick = 1.0, 0.0
        elif self.since_kick >= 0.0:
            self.since_kick = self.since_kick + dt
            if self.since_kick < p.kick_hold:
                kick = 1.0 - self.since_kick / p.kick_hold
        src = self.psi_route if p.turn_source == "route" else psi  # None: no route heading yet, reads 0
        turn = self.turn_signal(src, dt) if "turn" in p.signals and src is not None else 0.0
        self.time = self.time + dt
        start = 0.0
        if "start" in p.signals and self.psi_route is not None and self.time < p.start_time:
            gap = _wrap_pi(psi - self.psi_route_h)
            gap = -gap if gap < 0.0 else gap
            start = gap - p.start_dead if gap > p.start_dead else 0.0
        sig = [{"one": 1.0, "uphill": up, "lateral": side, "stall": stall, "kick": kick, "turn": turn,
                "start": start}[k] for k in p.signals]
        M = 0.0
        for g in range(len(sig)):
            M = M + sig[g] * p.mix[g]
        M = 0.0 if M < 0.0 else (1.0 if M > 1.0 else M)
        vv = self.params.speed(self.spec)
        hi = self.lo + self.stroke
        out = np.empty(n)
        for a, d in enumerate(self.dirs):
            wx = m[0] * d[0] + m[1] * d[1] + m[2] * d[2]
            wy = m[3] * d[0] + m[4] * d[1] + m[5] * d[2]
            wz = m[6] * d[0] + m[7] * d[1] + m[8] * d[2]
            phi = basis((c * wx + s * wy, -s * wx + c * wy, wz))
            A = B = 0.0
            for g in range(len(sig)):
                fa = fb = 0.0
                for k in range(NB):
                    fa = fa + p.a[NB * g + k] * phi[k]
                    fb = fb + p.b[NB * g + k] * phi[k]
                A = A + sig[g] * fa
                B = B + sig[g] * fb
            target = 0.5 + A
            target = 0.0 if target < 0.0 else (1.0 if target > 1.0 else target)
            ell = (L[a] - self.lo) / self.stroke
            lw = law[a] / vv
            u = p.w_law * lw + p.gain * (target - ell) + B
            u = -1.0 if u < -1.0 else (1.0 if u > 1.0 else u)
            if M > 0.0:
                u = (1.0 - M) * u + M * lw
            out[a] = vv * u
            La = L[a] + out[a] * dt
            L[a] = self.lo if La < self.lo else (hi if La > hi else La)
        return out


__all__ = ["MAX_LEGS", "MAX_SIGNALS", "NB", "SIGNALS", "PolicyLaw", "PolicyParams", "basis", "core_policy_params",
           "save_policy"]
