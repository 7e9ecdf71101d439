"""Commands that stay out of the slave's self-collision on their way to the target.

The mapping's own avoidance (the contact post-step of the subspace, joint and geometric
methods, the self-collision limit of fingertip IK) makes each *target* collision-free. The
loop's safety then moves the command toward it at most a velocity limit per tick, joint by
joint: a straight line in joint space, which can pass through collision between two
collision-free poses (two fingers crossing, a finger folding through the palm). The guard
checks each command and, where it overlaps, replaces it by the nearest pose out of
collision (:class:`~retarget.mappings.avoidance.ContactPostStep`, avoidance only), which the
safety then keeps within the same tick's velocity reach and the limits.

It is on whenever the mapping avoids collisions. A command equal to the mapping's own output
(the target reached, the velocity limit not active) is clear by the mapping's avoidance and
is not checked again; any other command costs one collision check of the slave (about 15 us
on the Allegro) and a QP only when it overlaps.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from retarget.mappings.avoidance import ContactPostStep
from retarget.mappings.base import Mapping
from retarget.model.hand import Hand

FloatArray = NDArray[np.float64]

__all__ = ["CollisionGuard", "avoids_collisions"]


def avoids_collisions(mapping: Mapping) -> bool:
    """True when ``mapping`` keeps its outputs out of the slave's self-collision: a contact
    post-step with avoidance on, or fingertip IK with its self-collision limit."""
    post = getattr(mapping, "post", None)
    if isinstance(post, ContactPostStep) and post.avoid:
        return True
    ik = getattr(mapping, "ik", None)
    return getattr(ik, "collision", None) is not None


class CollisionGuard:
    """Moves a command that overlaps the slave's own links the least joint distance out of
    collision (radians / metres of the slave's joints). :attr:`moved` counts the commands
    it changed."""

    def __init__(self, slave: Hand) -> None:
        # the nearest clear pose of each command: no release limit (that is for a mapping's
        # frame-to-frame continuity; the safety limits the command's speed here)
        self.post = ContactPostStep(slave, avoid=True, pinch=False, release=False)
        self.moved = 0

    @property
    def active(self) -> bool:
        """False for a slave without collision geometry (nothing to check)."""
        return self.post.avoid

    def apart(self, command: FloatArray) -> FloatArray | None:
        """The pose out of collision nearest to ``command`` (n,), or None when ``command``
        is already clear."""
        q = self.post.apply(command)
        if np.array_equal(q, command):
            return None
        self.moved += 1
        return q

    def vouched(self) -> None:
        """This tick's command is the mapping's own clear output (not checked): the next
        overlapping command starts from itself, not from a pose before it."""
        self.post.reset()
