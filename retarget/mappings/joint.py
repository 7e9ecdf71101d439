"""Joint mapping (the paper's baseline 1): each slave joint copies one master joint through a
table (:mod:`retarget.mappings.joint_table`): ``q_s = sign * scale * q_m + offset``, the rest of the
slave's joints held at its origin, the output clamped to the slave's limits."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from retarget.mappings.base import FloatArray, Mapping, MappingResult, clamp_counts
from retarget.mappings.joint_roles import generated_table
from retarget.mappings.joint_table import (
    JointTable,
    check_table,
    load_table,
    locate_table,
    table_folders,
)
from retarget.mappings.options import JointOptions, resolve_options
from retarget.model.hand import Hand

if TYPE_CHECKING:
    from retarget.mappings.avoidance import ContactPostStep


class JointMapping(Mapping):
    """Table-driven joint-to-joint mapping.

    ``options`` (:class:`~retarget.mappings.options.JointOptions`): ``table``, a
    :class:`~retarget.mappings.joint_table.JointTable` or a table file; by default the
    ``MASTER__SLAVE.toml`` table found in the registry folders (see
    :func:`~retarget.mappings.joint_table.table_folders`; ``table_registry`` adds folders
    searched first); a pair without one gets a table generated from the joints' roles
    (:mod:`retarget.mappings.joint_roles`: the identity for the same joints).
    """

    method = "joint"

    def __init__(
        self, master: Hand, slave: Hand, options: JointOptions | None = None, **keywords: Any
    ) -> None:
        super().__init__(master, slave)
        self.options = resolve_options(JointOptions, options, keywords, self.method)
        table = self.options.table
        if table is None:
            folders = table_folders(self.options.table_registry, (master, slave))
            found = locate_table(master.name, slave.name, folders)
            table = load_table(found) if found is not None else generated_table(master, slave)
        elif not isinstance(table, JointTable):
            table = load_table(table)
        check_table(table, master, slave)
        self.table = table
        self._source = np.array([master.joint_names.index(e.master) for e in table.entries])
        self._target = np.array([slave.joint_names.index(e.slave) for e in table.entries])
        self._gain = np.array([e.gain for e in table.entries])
        self._offset = np.array([e.offset for e in table.entries])
        self._base = np.array(slave.origin, dtype=float)
        avoid, pinch = self.options.post_step
        #: the contact post-step (:mod:`retarget.mappings.avoidance`), or None
        self.post: ContactPostStep | None = None
        if avoid or pinch:
            # deferred: the post-step loads MuJoCo and daqp, which this method never needs
            # without it
            from retarget.mappings.avoidance import ContactPostStep

            self.post = ContactPostStep(slave, master, avoid=avoid, pinch=pinch)

    def unclamped(self, q_master: ArrayLike) -> FloatArray:
        """Slave joint values before clamping, (n_slave,) or (T, n_slave)."""
        q = self.master.check_frames(q_master)
        out = np.broadcast_to(self._base, (*q.shape[:-1], self.slave.n)).copy()
        out[..., self._target] = q[..., self._source] * self._gain + self._offset
        return out

    def map(self, q_master: ArrayLike) -> MappingResult:
        """Map (n_master,) or (T, n_master) joint values; see :class:`MappingResult`."""
        q, clamped, frames = clamp_counts(
            self.unclamped(q_master), self.slave.lower, self.slave.upper
        )
        if self.post is not None:
            q = self.post.map_frames(q_master, q)
        return MappingResult(q=q, clamped=clamped, clamped_frames=frames)

    def reset(self) -> None:
        """Forget the contact post-step's previous frame (nothing else carries over)."""
        if self.post is not None:
            self.post.reset()
