"""Random building plans: whole multi-storey buildings drawn from ranges, as labelled :class:`Scene` meshes.

Eight families (:data:`app.sim.scene.FAMILIES`) each have their own layout logic in a module of this
package; they share the pieces of :mod:`app.sim.plans.parts` (walls with doorways, slabs with holes,
railings, ceilings), :mod:`app.sim.plans.furniture` and :mod:`app.sim.plans.rooms`, fill a
:class:`~app.sim.plans.core.Layout`, and :mod:`app.sim.plans.assemble` turns that into the mesh. A building
is drawn in its own frame and then turned by a random angle about z and moved by a national-grid sized
offset, so nothing downstream may rely on axes aligned with x and y.

>>> plan = draw_plan(3)
>>> plan.family, plan == draw_plan(3)
('atrium', True)
"""

from __future__ import annotations

import importlib
from types import ModuleType

from app.errors import InvalidConfig
from app.sim.plans.assemble import assemble
from app.sim.plans.core import Layout
from app.sim.plans.spec import PlanSpec, draw_common, plan_rng
from app.sim.scene import FAMILIES, Scene

__all__ = ["PlanSpec", "build_scene", "draw_plan", "random_scene"]


def _module(family: str) -> ModuleType:
    """The layout module of a family: ``app.sim.plans.<family>``."""
    return importlib.import_module(f"app.sim.plans.{family}")


def draw_plan(seed: int, *, family: str | None = None) -> PlanSpec:
    """The parameters of building ``seed`` (deterministic); ``family`` None draws it from the seed.

    The family cycles with ``seed % 8`` and the main stair type with ``seed // 8``, so any run of 48
    consecutive seeds holds every family with every stair type.

    Raises
    ------
    InvalidConfig
        ``family`` is not one of :data:`app.sim.scene.FAMILIES`.
    """
    if family is not None and family not in FAMILIES:
        raise InvalidConfig(f"unknown building family {family!r}; choose one of {', '.join(FAMILIES)}")
    rng = plan_rng(seed, 0)
    common = draw_common(seed, family, rng)
    module = _module(common["family"])
    values = module.draw(rng, common)
    params = {k: v for k, v in values.items() if k not in common}
    common.update({k: v for k, v in values.items() if k in common})
    common["params"] = params
    return PlanSpec(**common)


def build_scene(plan: PlanSpec) -> Scene:
    """The labelled mesh and truth tables of a drawn plan (world frame)."""
    layout = Layout(plan, plan_rng(plan.seed, 1))
    _module(plan.family).layout(layout)
    return assemble(layout)


def random_scene(seed: int, *, family: str | None = None) -> Scene:
    """``build_scene(draw_plan(seed, family=family))``, named ``random-<seed>``, its spec in ``metadata``."""
    return build_scene(draw_plan(seed, family=family))
