"""IPCC's oracles (thesis ch. 3, "Custom oracle"): MVO, LSO and GSO.

- MVO: for each link, the object point closest to it (the deepest one when
  it penetrates), argmin_y g(x, y).
- LSO: for each link, the best-scoring point among the ``lso_points``
  cloud points nearest its MVO point (the thesis' neighbourhood B_r(y_M*)
  with r chosen to hold 2,000 points).
- GSO: the best-scoring point of the whole cloud, per link.

The score of a point y is w1 * (-s_0 . s_z(y, 1)) + w2 * exp(-g(x, y) / g_scale):
s_0 is the object's wrench residual at the current forces, s_z(y, 1) the
wrench of a unit push along the robot's normal at y, so the first term
rewards points whose push reduces the residual and the second points close
to the robot. The thesis writes exp(-g); ``g_scale`` (1 cm) gives the
distance its units.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from contactbench.planners import sip
from contactbench.planners.ipcc.problem import IpccConfig, IpccProblem


class IpccOracle:
    """Adds points to the index set at a configuration (one per link of the robot)."""

    def __init__(self, problem: IpccProblem, cfg: IpccConfig,
                 kdtree: cKDTree | None = None) -> None:
        self.p, self.cfg = problem, cfg
        self._tree = cKDTree(problem.points) if kdtree is None else kdtree

    def score(self, q: np.ndarray, ids: np.ndarray, s0: np.ndarray,
              ) -> tuple[np.ndarray, np.ndarray]:
        """(scores, nearest links) of cloud points ``ids`` at q (module docstring)."""
        pts = self.p.points[ids]
        rd = self.p.link_sdfs.distance(q, pts)
        n, r = rd.normal, pts - self.p.com
        wrench = np.concatenate([n, np.cross(r, n)], axis=1)
        w1, w2 = self.cfg.score_weights
        s = w1 * -(wrench @ s0) + w2 * np.exp(-rd.distance / self.cfg.g_scale)
        return s, rd.link

    def __call__(self, q: np.ndarray, index: sip.IndexSet, s0: np.ndarray) -> sip.IndexSet:
        """``index`` with one point per meshed link added (``s0``: the wrench residual)."""
        out = index.copy()
        nearest, depth = self.p.link_sdfs.nearest_per_link(q, self.p.points, self._tree)
        links = self.p.link_sdfs.links
        if self.cfg.oracle == "lso":
            k = min(self.cfg.lso_points, len(self.p.points))
            hoods = [np.atleast_1d(self._tree.query(self.p.points[int(y)], k=k)[1])
                     for y in nearest]
        elif self.cfg.oracle == "gso":
            hoods = [np.arange(len(self.p.points))] * len(links)
        if self.cfg.oracle != "mvo":
            # Every neighbourhood scored in one query: a point's score does not
            # depend on the others, so each link sees the values (and the order,
            # hence argmax's ties) its own query would give.
            union, inverse = np.unique(np.concatenate(hoods), return_inverse=True)
            scores, nearest_link = self.score(q, union, s0)
            bounds = np.cumsum([0, *(len(h) for h in hoods)])
        for row, link in enumerate(links):
            y_m = int(nearest[row])
            pick = y_m
            if self.cfg.oracle != "mvo":
                at = inverse[bounds[row]:bounds[row + 1]]
                # A point counts for the link it was drawn for only.
                s = np.where(nearest_link[at] == link, scores[at], -np.inf)
                if np.isfinite(s).any():
                    pick = int(hoods[row][int(np.argmax(s))])
            out.add(0, self.p.points[pick], pick, self.cfg.d_min)
            if pick != y_m and depth[row] <= self.cfg.g_min:
                # Alg. 3.1 l. 22: a point deeper than g_min joins at once.
                out.add(0, self.p.points[y_m], y_m, self.cfg.d_min)
        return out
