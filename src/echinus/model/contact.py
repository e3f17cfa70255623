"""Soft-sphere contact parameters (paper Eq. 7-16) and their defaults.

Default choice (docs/model.md, "Choosing the contact parameters"): the prototype's floor is rigid, and
a stiff k_n would force a tiny time step (the paper, Sec. 3.1). We take k_n = 2e4 N/m: the robot's
weight on three feet then sinks each foot by about 0.3 mm (0.15 % of the leg stroke), while the
contact's natural period 2 pi sqrt(m_eff / k_n) = 35 ms spans 70 steps at the default dt = 0.5 ms.
Damping comes from a restitution of 0.3 (a rubber foot on a hard floor), with m_eff one third of the
robot's mass (one of three stance feet). k_s = 2/7 k_n and c_s = c_n / 2 are the usual DEM ratios;
mu_s = 0.6 is a rubber foot on a wooden or concrete floor.

C++ twin: cpp/include/echinus/contact.hpp (the soft-sphere force law, Eq. 6-16).
"""

# Paper: Yang et al., "Contact Mechanics-based Gait Generation and Trajectory Tracking Algorithm for
# Radial-skeleton Robots" (Beihang University, 2022); its Eq., Fig., Table and Sec. numbers are cited here.

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

from echinus.util import validation as v


def damping_ratio_from_restitution(e: float) -> float:
    """zeta for a linear spring-dashpot with restitution e (LAMMPS/LIGGGHTS convention)."""
    le = math.log(e)
    return -le / math.sqrt(math.pi**2 + le * le)


_DEFAULT_E = 0.3


_DEFAULT_KN = 2.0e4  # [N/m]


_DEFAULT_MEFF = 1.8196 / 3.0  # [kg] one of three stance feet


_DEFAULT_CN = 2.0 * damping_ratio_from_restitution(_DEFAULT_E) * math.sqrt(_DEFAULT_MEFF * _DEFAULT_KN)


@dataclass(frozen=True)
class ContactParams:
    """Contact coefficients in SI units.

    k_n: normal stiffness [N/m] (Eq. 7); c_n: normal damping [N s/m] (Eq. 8);
    k_s: tangential stiffness [N/m] (Eq. 14); c_s: tangential damping [N s/m] (Eq. 15);
    mu_s: Coulomb friction coefficient [-] (Eq. 16).
    """

    k_n: float = _DEFAULT_KN
    c_n: float = _DEFAULT_CN
    k_s: float = 2.0 / 7.0 * _DEFAULT_KN
    c_s: float = _DEFAULT_CN / 2.0
    mu_s: float = 0.6

    def __post_init__(self) -> None:
        self._validate(None)

    def _validate(self, source: str | None) -> None:
        pre = "contact." if source else ""
        v.positive(self.k_n, pre + "k_n", source, "N/m")
        v.nonneg(self.c_n, pre + "c_n", source, "N s/m")
        v.nonneg(self.k_s, pre + "k_s", source, "N/m")
        v.nonneg(self.c_s, pre + "c_s", source, "N s/m")
        v.in_range(self.mu_s, pre + "mu_s", 0.0, 10.0, source=source)

    @classmethod
    def from_restitution(
        cls,
        e: float = 0.3,
        *,
        k_n: float = 2.0e4,
        mass: float = 1.8196 / 3.0,
        mu_s: float = 0.6,
        k_s_ratio: float = 2.0 / 7.0,
        c_s_ratio: float = 0.5,
    ) -> ContactParams:
        """Damping from a coefficient of restitution e in (0, 1] for a contact of effective mass
        ``mass`` [kg]: c_n = 2 zeta sqrt(m k_n), zeta = -ln e / sqrt(pi^2 + ln^2 e).
        (With no tension allowed the realised restitution is a little higher; see docs/model.md.)"""
        e = v.in_range(e, "restitution", 0.0, 1.0, lo_open=True)
        k_n = v.positive(k_n, "k_n", unit="N/m")
        m = v.positive(mass, "mass", unit="kg")
        c_n = 2.0 * damping_ratio_from_restitution(e) * math.sqrt(m * k_n)
        return cls(k_n=k_n, c_n=c_n, k_s=k_s_ratio * k_n, c_s=c_s_ratio * c_n, mu_s=mu_s)

    def replace(self, **kw: float) -> ContactParams:
        d = asdict(self)
        d.update(kw)
        return ContactParams(**d)

    def to_dict(self) -> dict[str, float]:
        return asdict(self)

    @classmethod
    def from_dict(cls, table: dict[str, Any], source: str | None = None) -> ContactParams:
        """``[contact]`` with k_n, c_n, k_s, c_s, mu_s, or ``restitution`` (+ k_n, mu_s)."""
        v.known_keys(table, {"k_n", "c_n", "k_s", "c_s", "mu_s", "restitution", "mass"}, "contact", source)
        t = dict(table)
        try:
            if "restitution" in t:
                extra = set(t) & {"c_n", "k_s", "c_s"}
                if extra:
                    raise v.ConfigError(
                        f"{v.where(source, 'contact')}: 'restitution' sets damping; do not also give {sorted(extra)}"
                    )
                return cls.from_restitution(
                    t.pop("restitution"), k_n=t.get("k_n", 2.0e4), mass=t.get("mass", 1.8196 / 3.0),
                    mu_s=t.get("mu_s", 0.6),
                )
            t.pop("mass", None)
            p = cls.__new__(cls)
            for k, val in {**asdict(cls()), **t}.items():
                object.__setattr__(p, k, float(v.finite(val, k, source)))
            p._validate(source)
            return p
        except v.ConfigError as e:
            if source and not str(e).startswith(source):
                raise v.ConfigError(f"{source}: contact: {e}") from None
            raise

    def _to_core(self) -> Any:
        from echinus import _core

        return _core.ContactParams(self.k_n, self.c_n, self.k_s, self.c_s, self.mu_s)
