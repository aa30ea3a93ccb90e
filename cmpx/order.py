"""The default learning order of protocol (c): the holes that span the layout first.

``task.order``'s policies (``spanning``, ``uncertainty``, ``random``, a list)
are applied in :func:`cmpx.protocols.expansion_order`; the spanning order,
which both ``spanning`` and ``uncertainty`` start from, is a function of the
hole positions alone, here.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def spanning_order(holes: Sequence[Sequence[float]]) -> list[int]:
    """The default learning order of protocol (c): holes that span the layout first.

    The extremes in x and y first (min x, max y, max x, min y), then again and
    again the hole farthest from those already chosen (farthest-point order;
    ties go to the lower index), so that later holes are interpolated, as in
    the paper's Fig. 4(c). For the 13-hole diamond of
    ``configs/task/peg_in_hole.yaml``: the four tips, the centre, the four
    off-axis corners, the four inner neighbours.

    Parameters
    ----------
    holes : sequence of [x, y], shape (H, 2)
        Hole positions [m].

    Returns
    -------
    list of int, length H
        Every index into ``holes`` once, in learning order.
    """
    pts = np.asarray(holes, dtype=float)
    order: list[int] = []
    for k in (int(np.argmin(pts[:, 0])), int(np.argmax(pts[:, 1])),
              int(np.argmax(pts[:, 0])), int(np.argmin(pts[:, 1]))):
        if k not in order:
            order.append(k)
    while len(order) < len(pts):
        dist = np.linalg.norm(pts[:, None, :] - pts[None, order, :], axis=-1).min(axis=1)
        dist[order] = -1.0
        order.append(int(np.argmax(np.round(dist, 9))))  # rounding: ties by index
    return order
