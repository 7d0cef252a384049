"""Perturbed copies of the IRp-6 plant for robustness studies (built through MjSpec).

The simulated plant may differ from the model the controllers use:

* a payload of ``payload_kg`` at the flange (site ``flange`` on ``link6``), a solid
  sphere of radius :data:`PAYLOAD_RADIUS` welded there as a child body;
* viscous friction scaled by ``friction_scale`` (every joint's ``damping``);
* link masses perturbed by up to +-``mass_spread`` (a fraction), one independent uniform
  factor per link drawn from ``mass_seed``. A link's rotational inertia is scaled with
  its mass (same shape, different density), so the perturbed tensor stays physical.

The model file on disk is never written: every plant is a fresh spec, edited, compiled.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from irp6_mj.model.mjcf import compile_spec, load_spec
from irp6_mj.validation import check_count, check_real

PAYLOAD_MAX_KG = 50.0
"""Largest payload a study may put at the flange [kg]."""
FRICTION_SCALE_MAX = 100.0
"""Largest friction scale factor [-] (the scale must be > 0)."""
MASS_SPREAD_MAX = 0.9
"""Largest relative link-mass perturbation (a link keeps >= 10 % of its mass)."""
PAYLOAD_RADIUS = 0.05
"""Radius of the payload sphere [m] (its inertia is 2/5 m r^2 about each axis)."""

LINK_BODIES = ("link1", "link2", "link3", "link4", "link5", "link6")


def check_payload(value: Any, key: str = "payload_kg") -> float:
    """Validate a payload mass [kg] in [0, 50]."""
    return check_real(key, value, 0.0, PAYLOAD_MAX_KG, f"[0, {PAYLOAD_MAX_KG:g}] kg")


def check_friction_scale(value: Any, key: str = "friction_scale") -> float:
    """Validate a friction scale factor in (0, 100]."""
    return check_real(key, value, 0.0, FRICTION_SCALE_MAX, f"(0, {FRICTION_SCALE_MAX:g}] (a factor > 0)", open_lo=True)


def check_mass_spread(value: Any, key: str = "mass_spread") -> float:
    """Validate a relative link-mass perturbation in [0, 0.9]."""
    return check_real(key, value, 0.0, MASS_SPREAD_MAX, f"[0, {MASS_SPREAD_MAX:g}] (a fraction: 0.2 is +-20 %)")


@dataclass(frozen=True)
class PlantPerturbation:
    """How the simulated plant differs from the nominal model.

    Attributes:
        payload_kg: mass at the flange [kg], in [0, 50].
        friction_scale: factor on every joint's viscous friction, in (0, 100].
        mass_spread: relative link-mass perturbation, in [0, 0.9] (0.2: each link's
            mass times a factor drawn uniformly from [0.8, 1.2]).
        mass_seed: seed of those factors (integer >= 0).
    """

    payload_kg: float = 0.0
    friction_scale: float = 1.0
    mass_spread: float = 0.0
    mass_seed: int = 0

    def validated(self) -> PlantPerturbation:
        return PlantPerturbation(
            payload_kg=check_payload(self.payload_kg),
            friction_scale=check_friction_scale(self.friction_scale),
            mass_spread=check_mass_spread(self.mass_spread),
            mass_seed=check_count(self.mass_seed, "mass_seed"),
        )

    @property
    def is_nominal(self) -> bool:
        return self.payload_kg == 0.0 and self.friction_scale == 1.0 and self.mass_spread == 0.0

    def mass_factors(self, links: int = len(LINK_BODIES)) -> np.ndarray:
        """The mass factors of ``links`` links (the IRp-6's six by default; all 1 when
        ``mass_spread`` is 0)."""
        if self.mass_spread == 0.0:
            return np.ones(links)
        rng = np.random.default_rng(self.mass_seed)
        return 1.0 + self.mass_spread * rng.uniform(-1.0, 1.0, links)

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["mass_factors"] = [float(x) for x in self.mass_factors()]
        return out


def perturbed_spec(p: PlantPerturbation, path: str | Path | None = None) -> mujoco.MjSpec:
    """A fresh spec of the model (default ``models/scene.xml``) with ``p`` applied."""
    p = p.validated()
    spec = load_spec(path)
    for name, factor in zip(LINK_BODIES, p.mass_factors(), strict=True):
        if factor != 1.0:
            body = spec.body(name)
            body.mass = body.mass * factor
            body.inertia = np.asarray(body.inertia) * factor
    if p.friction_scale != 1.0:
        for joint in spec.joints:
            joint.damping = np.asarray(joint.damping) * p.friction_scale
    if p.payload_kg > 0.0:
        link6 = spec.body("link6")
        flange = spec.site("flange")
        payload = link6.add_body(name="payload", pos=np.asarray(flange.pos).copy())
        payload.explicitinertial = True
        payload.mass = p.payload_kg
        payload.inertia = np.full(3, max(0.4 * p.payload_kg * PAYLOAD_RADIUS**2, 1e-9))
        payload.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[PAYLOAD_RADIUS, 0, 0], density=0,
                         contype=0, conaffinity=0, group=2, rgba=[0.2, 0.4, 0.9, 1.0])  # fmt: skip
    return spec


def perturbed_plant(p: PlantPerturbation, path: str | Path | None = None) -> mujoco.MjModel:
    """Compile the model with perturbation ``p`` (validated first)."""
    return compile_spec(perturbed_spec(p, path), source=f"plant with {p}")
