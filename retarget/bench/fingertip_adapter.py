"""Drive our fingertip mapping (``retarget.mappings.fingertip``) with fingertip targets, for the
side-by-side comparison in :mod:`retarget.bench.peers`."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from retarget.bench.inputs import FINGERS
from retarget.errors import MappingError
from retarget.mappings import METHODS, mapping_class
from retarget.mappings.factory import mapping

if TYPE_CHECKING:
    from retarget.model.hand import Hand

FloatArray = NDArray[np.float64]


@dataclass
class FingertipSolver:
    """``solve(t)`` returns the slave's joint values for frame t; ``reset()`` forgets warm
    starts; ``note`` says how the targets were given."""

    solve: Callable[[int], FloatArray]
    reset: Callable[[], None]
    note: str


def fingertip_available() -> bool:
    """True when the fingertip method is registered and importable."""
    if "fingertip" not in METHODS:
        return False
    try:
        mapping_class("fingertip")
    except Exception:
        return False
    return True


def fingertip_solver(
    hand: Hand, q_human: FloatArray | None, vectors: FloatArray, scale: float
) -> FingertipSolver:
    """A solver for our fingertip mapping human -> ``hand`` on given fingertip targets.

    ``vectors`` (T, k, 3) [m]: wrist -> fingertip of the human fingers the mapping uses, in the
    human hand frame, ordered as :data:`retarget.bench.inputs.FINGERS`; ``scale`` is passed as
    the mapping's ``scale`` so its targets are ``scale * vectors`` in the slave's palm frame.
    ``q_human`` is unused (the tips are given directly, as for keypoint input).
    """
    if not fingertip_available():
        raise MappingError(
            "the fingertip method (retarget/mappings/fingertip.py) is not registered or not "
            "importable"
        )

    # the peers neither avoid self-collision nor pinch: the same problem for all three
    m = mapping("human", hand, method="fingertip", scale=scale, avoid_collisions=False, pinch=False)
    fingers = tuple(getattr(m, "fingers", ()))
    if not hasattr(m, "map_tips") or set(fingers) != set(FINGERS):
        raise MappingError(
            f"the fingertip mapping onto {hand.name!r} takes no fingertip targets for "
            f"{', '.join(FINGERS)}"
        )
    order = [FINGERS.index(f) for f in fingers]
    frames = [np.ascontiguousarray(v[order]) for v in vectors]

    def solve(t: int) -> FloatArray:
        result = m.map_tips(frames[t])
        return np.asarray(result.q)

    return FingertipSolver(
        solve=solve,
        reset=m.reset,
        note=(
            f"fingertip targets given directly (map_tips), scale {scale:g}, default IK options, "
            "self-collision avoidance and pinch off (as the peers)"
        ),
    )
