"""Support selection: which stance contacts carry the robot, and the support polygon.

A rigid robot with locked legs cannot in general touch with four or more contacts on uneven
ground (or with unequal legs), so the closure makes three of them hard (a *support
triple*); every other stance contact either touches within ``carry_tol`` (it then carries
too) or is **lifted** (gap > ``carry_tol``); none may penetrate by more than ``touch_tol``.

With three or fewer stance legs all of them are hard. With more, triples are tried: first
those made of legs that carried the robot at the previous step, largest triangle first,
then the others. A triple is accepted when the solve converges, no other stance contact
penetrates the terrain by more than ``touch_tol`` and the ground projection of the centre of
mass lies inside the support polygon (convex hull of the carrying contacts) within
``com_tol``. If no triple passes, the one without penetration with the largest CoM margin
is used (the robot is then tipping; the runner's stability check decides). For a
quadrilateral this reproduces statics: the robot rocks on its "high" diagonal and rests on
the triangle that holds the CoM. Soft (no-slip) rows are kept only for legs that carried at
the previous step: a leg touching down has none in that step (it lands where it lands); a
leg that carried and lifts by more than ``carry_tol`` loses them and the triple is solved
again, unless that re-solve would put one of the other contacts into the ground (then it
sits on the boundary: the solve that held it is used).

Compliant legs
--------------
A stance wheel whose leg has passive joints compliant while rolling (the description's
``compliant``, e.g. a rover's suspension swing) **conforms**: it is always hard, its
compliant joints being closure unknowns, and the triples above are chosen among the rigid
wheels only (none when every wheel conforms). When the solve leaves a conforming wheel's
joint at a limit (its compliance ran out), that wheel is held there (the joint no longer an
unknown) and tried released from the hard set, one such wheel at a time: if it then
penetrates, it pushes on the ground and stays hard, as a rigid contact at its stop;
otherwise it lifts (or just touches), held up by its stop. The wheels found lifting are
released together (any of them that then penetrates is made hard again). If these solves
fail while the first one converged, the first is used (every wheel down, some at their
stops). Without compliant legs the selection is the rigid one, unchanged.

Points are world xy [m]; polygons are counter-clockwise.
"""

from __future__ import annotations

import math
from dataclasses import replace
from itertools import combinations

import numpy as np
import pinocchio as pin

from hybrid_qp.geometry import convex_hull
from hybrid_qp.sim.plant.closure import Closure, ClosureSolution
from hybrid_qp.sim.plant.contact import Stance

__all__ = ["candidate_triples", "convex_hull", "select_support", "support_margin",
           "triangle_area"]


def support_margin(points_xy: np.ndarray, com_xy: np.ndarray) -> float:
    """Signed distance [m] of ``com_xy`` (2,) inside the convex hull of ``points_xy`` (k, 2).

    Positive inside, negative outside; ``-inf`` for fewer than three non-collinear points.
    """
    h = convex_hull(np.asarray(points_xy, dtype=float))
    if len(h) < 3:
        return -math.inf
    cx, cy = float(com_xy[0]), float(com_xy[1])
    margin = math.inf
    for (px, py), (qx, qy) in zip(h, h[1:] + h[:1]):
        ex, ey = qx - px, qy - py
        margin = min(margin, (ex * (cy - py) - ey * (cx - px)) / math.hypot(ex, ey))
    return margin


def triangle_area(p: np.ndarray) -> float:
    """Area [m^2] of the triangle of the xy parts of the rows of ``p`` (3, >=2)."""
    a, b, c = (tuple(row[:2]) for row in np.asarray(p, dtype=float).tolist())
    return _area(a, b, c)


def _area(a: tuple[float, float], b: tuple[float, float], c: tuple[float, float]) -> float:
    """Area [m^2] of the triangle of three xy points (floats)."""
    return 0.5 * abs((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))


def candidate_triples(ref_points: np.ndarray, carried: set[int]) -> list[tuple[int, ...]]:
    """The hard sets to try, in order, for ``k`` contacts at ``ref_points`` (k, >=2).

    ``k <= 3``: all contacts. Otherwise the triples (of area > 1e-6 m^2, unless none is),
    those within ``carried`` (contact positions) first, each group largest first.
    """
    k = len(ref_points)
    if k <= 3:
        return [tuple(range(k))]
    triples: list[tuple[int, ...]] = list(combinations(range(k), 3))
    xy = [tuple(row) for row in ref_points[:, :2].tolist()]
    areas = {tr: _area(xy[tr[0]], xy[tr[1]], xy[tr[2]]) for tr in triples}
    big = [tr for tr in triples if areas[tr] > 1e-6] or triples
    return sorted(big, key=lambda tr: (not set(tr) <= carried, -areas[tr]))


def select_support(closure: Closure, T0: pin.SE3, qj0: np.ndarray, st: Stance,
                   prev_support: set[int], ref_points: np.ndarray
                   ) -> tuple[ClosureSolution, int]:
    """Pick the support (hard set) and solve (module docstring).

    Args:
        closure: The closure to solve with.
        T0, qj0: Start configuration (joints already integrated).
        st: The stance contacts (soft constraints only where ``st.target``).
        prev_support: Legs that carried the robot at the previous step.
        ref_points: (k, 3) the contacts' previous positions (to order the triples).

    Returns:
        The chosen solution (``carrying``, ``penetration`` and ``margin`` filled) and the
        Gauss-Newton iterations spent in total.
    """
    o = closure.options
    k = st.k
    legs = st.legs.tolist()
    # soft (no-slip) rows for the legs that carried at the previous step; a leg touching
    # down this step has none (it is re-planted where it lands)
    carried = {j for j in range(k) if legs[j] in prev_support}
    conforming = [j for j in range(k) if st.kind == "wheel" and st.passive[j].size]
    rigid = [j for j in range(k) if j not in conforming]
    if conforming:
        triples = [tuple(rigid[t] for t in tri)
                   for tri in candidate_triples(ref_points[rigid],
                                                {t for t, j in enumerate(rigid) if j in carried})
                   ] if rigid else [()]
    else:
        triples = candidate_triples(ref_points, carried)
    total = 0
    best: ClosureSolution | None = None
    best_key: tuple[float, ...] = ()
    for tri in triples:
        if conforming:
            sol, hard, iters = _solve_conforming(closure, T0, qj0, st, tri, conforming,
                                                 carried)
            total += iters
        else:
            hard = tri
            keep = set(carried)
            before: ClosureSolution | None = None
            for attempt in range(3):
                soft = tuple(st.target and j in keep for j in range(k))
                sol = closure.solve(T0, qj0, st, tri, soft)
                total += sol.iterations
                if not sol.finite:
                    break
                if before is not None and any(float(sol.ev.gap[j]) < -o.touch_tol
                                              for j in range(k) if j not in tri):
                    # released, a contact that had lifted goes into the ground: it is at the
                    # boundary, not free; keep the solve that held it (it stays up)
                    sol = before
                    break
                gone = {j for j in keep if j not in tri
                        and abs(float(sol.ev.gap[j])) > o.carry_tol}
                if not gone or attempt == 2:
                    break
                keep -= gone
                before = sol
        others = [j for j in range(k) if j not in hard]
        touching = {j for j in others if abs(float(sol.ev.gap[j])) <= o.carry_tol} \
            if sol.finite else set()
        sol.carrying = tuple(sorted(set(hard) | touching))
        if not sol.finite:
            key: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
        else:
            sol.penetration = max([0.0] + [-float(sol.ev.gap[j]) for j in others])
            ok_pen = sol.penetration <= o.touch_tol
            if k > 3 and ok_pen and len(sol.carrying) < k:
                com = closure.kin.com(sol.T, sol.qj)
                sol.margin = support_margin(sol.ev.point[list(sol.carrying), :2], com)
            if sol.converged and ok_pen and sol.margin >= -o.com_tol:
                return sol, total
            key = (1.0, float(ok_pen), sol.margin if ok_pen else -sol.penetration,
                   float(sol.converged))
        if best is None or key > best_key:
            best, best_key = sol, key
    assert best is not None  # candidate_triples is never empty
    return best, total


def _solve_conforming(closure: Closure, T0: pin.SE3, qj0: np.ndarray, st: Stance,
                      tri: tuple[int, ...], conforming: list[int], carried: set[int]
                      ) -> tuple[ClosureSolution, tuple[int, ...], int]:
    """Solve with the conforming wheels hard (module docstring, *Compliant legs*).

    Returns the solution, its hard set and the Gauss-Newton iterations spent.
    """
    o = closure.options
    k = st.k
    lo, hi = closure.model.lower, closure.model.upper

    def solve(stc: Stance, q: np.ndarray, hard: set[int], soft: set[int]
              ) -> tuple[ClosureSolution, tuple[int, ...]]:
        h = tuple(sorted(hard))
        return closure.solve(T0, q, stc, h, tuple(st.target and j in soft
                                                  for j in range(k))), h

    hard = set(tri) | set(conforming)
    first, h_first = sol, h = solve(st, qj0, hard, carried)
    total = sol.iterations
    # joints at a stop: where the solve left them (its last iterate if it failed)
    q_ref = sol.qj if np.isfinite(sol.qj).all() else qj0
    stops = {j for j in conforming
             if np.any((q_ref[st.passive[j]] <= lo[st.passive[j]])
                       | (q_ref[st.passive[j]] >= hi[st.passive[j]]))}
    if not stops:
        return sol, h, total
    # the wheels whose compliance ran out: held at their stops; one released from the hard
    # set lifts (its stop holds it up) unless it then penetrates (it pushes on the ground)
    q = qj0.copy()
    empty = np.zeros(0, dtype=int)
    for j in stops:
        q[st.passive[j]] = q_ref[st.passive[j]]
    held = replace(st, passive=[empty if j in stops else p for j, p in enumerate(st.passive)],
                   iv=[empty if j in stops else v for j, v in enumerate(st.iv)])
    lift = set()
    for j in sorted(stops):
        test, _ = solve(held, q, hard - {j}, carried - {j})
        total += test.iterations
        if test.finite and float(test.ev.gap[j]) >= -o.touch_tol:
            lift.add(j)
    sol, h = solve(held, q, hard - lift, carried - lift)
    total += sol.iterations
    pushing = {j for j in lift if not sol.finite or float(sol.ev.gap[j]) < -o.touch_tol}
    if pushing:  # released together, some of them do push
        sol, h = solve(held, q, (hard - lift) | pushing, carried - (lift - pushing))
        total += sol.iterations
    if first.converged and not (sol.finite and sol.converged):
        return first, h_first, total  # every wheel on the ground, some at their stops
    return sol, h, total
