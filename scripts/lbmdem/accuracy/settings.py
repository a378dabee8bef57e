"""The knobs of one run of the cost/accuracy map, and the fix lines they stand for."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

from lbmdem.experiments.decks import TRT_MAGIC

CS_LATTICE = 1.0 / math.sqrt(3.0)  # lattice speed of sound, D3Q19 (Krueger et al. 2017, eq. 3.60)


@dataclass(frozen=True)
class Settings:
    """One point of the map. Lengths are in grain diameters, speeds in Mach numbers, so one Settings means the
    same lattice for every scene (the scene supplies the physical diameter and speed)."""

    d_dx: float = 8.0  # grain (volume-equivalent) diameter over dx
    mach: float = 0.1  # lattice velocity of the scene's u_max over cs (sets dt_lbm)
    precision: str = "double"  # fix lbm/fluid precision
    collision: str = "trt"  # fix lbm/fluid collision
    magic: float = TRT_MAGIC  # TRT magic parameter (decks.TRT_MAGIC: fix lbm/fluid's default 3/16)
    cs: float = 0.1  # Smagorinsky constant, 0 = no LES
    bulk_tau: float = 1.0  # bulk relaxation time (lattice units), 0 = the collision's own bulk viscosity
    shrink: float = 0.0  # Sk of fix lbm/couple (fluid-only shrink, paper eq. 2)
    substeps: int = 10  # DEM steps per LBM step
    interpolation: str = "bouzidi"  # fix lbm/couple interpolation: bouzidi | simple
    geometry_tolerance: float = 0.1  # fix lbm/couple geometry_tolerance [dx]
    mass_conserving: bool = True  # fix lbm/couple mass_conserving (what every experiment deck uses)

    def with_(self, **changes: Any) -> "Settings":
        return replace(self, **changes)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Settings":
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in names})

    @classmethod
    def same(cls, stored: dict[str, Any], s: "Settings") -> bool:
        """Whether a stored record's settings are s; knobs added after the record was written take their
        defaults (the value the run had)."""
        return cls.from_dict(stored) == s

    def dt_lbm(self, dx: float, u_max: float) -> float:
        """LBM time step that puts u_max at Mach ``mach``: u_max dt/dx = mach cs."""
        return self.mach * CS_LATTICE * dx / u_max

    def bulk_viscosity(self, dx: float, dt_lbm: float) -> float:
        """Kinematic bulk viscosity [m^2/s] of bulk_tau: nu_b = (2/9)(bulk_tau - 1/2) dx^2/dt (Dellar 2001)."""
        return 2.0 / 9.0 * (self.bulk_tau - 0.5) * dx * dx / dt_lbm

    def tau(self, nu: float, dx: float, dt_lbm: float) -> float:
        return 0.5 + 3.0 * nu * dt_lbm / (dx * dx)

    def model_keywords(self, dx: float, dt_lbm: float) -> list[str]:
        """fix lbm/fluid keywords of the fluid model: collision, LES, bulk viscosity, precision (defaults left out)."""
        parts = []
        if self.collision != "trt":
            parts.append(f"collision {self.collision}")
        elif self.magic != TRT_MAGIC:
            parts.append(f"magic {self.magic:g}")
        if self.cs > 0:
            parts.append(f"Cs {self.cs:g}")
        if self.bulk_tau > 0:
            parts.append(f"bulk_viscosity {self.bulk_viscosity(dx, dt_lbm):.6g}")
        if self.precision != "double":
            parts.append(f"precision {self.precision}")
        return parts

    def fluid_keywords(self, dx: float, dt_lbm: float) -> str:
        """The map's knobs as fix lbm/fluid keywords (dx, nu, rho, boundaries and drive are the scene's)."""
        return " ".join([f"dt_lbm {dt_lbm:.10g}"] + self.model_keywords(dx, dt_lbm))

    def couple_keywords(self) -> str:
        parts = [f"shrink {self.shrink:g} buoyancy yes"]
        if self.interpolation != "bouzidi":
            parts.append(f"interpolation {self.interpolation}")
        elif self.mass_conserving:
            parts.append("mass_conserving yes")
        parts.append(f"geometry_tolerance {self.geometry_tolerance:g}")
        return " ".join(parts)

    def label(self, base: "Settings | None" = None) -> str:
        """Short text of the knobs that differ from ``base`` (all of them without one)."""
        mine, other = self.as_dict(), (base or Settings(d_dx=-1)).as_dict()
        diff = [f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in mine.items() if other.get(k) != v]
        return " ".join(diff) or "baseline"
