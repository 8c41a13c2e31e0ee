"""Tip-over measures: the paper's eqs. (14)-(16) and the force-angle measure.

Conventions (owned here; they resolve the reading notes on eqs. 14, 15, 16):

* Everything is expressed in the body frame B. ``up_B`` is the world vertical ``+z_W`` in
  B, ``R_world_B^T e_z`` (:func:`up_in_body`); it replaces the paper's "gravity vector"
  ``g`` of eq. (15), whose printed form belongs to another angle convention (see
  :func:`up_in_body`). ``up_B`` is normalised before use.
* Contacts are ordered **counter-clockwise seen from above** (about ``up_B``), by the angle
  of their projection around the contacts' centroid; the cycle starts at the lowest input
  index. Edge ``i`` joins contact ``order[i]`` to ``order[i+1]`` (cyclic). The contacts are
  assumed to be in convex position (they are for a stance of legs); with a reflex vertex
  the measure is conservative (an edge line can pass between the CoM and the hull).
* Eq. (14), normalised: ``v_i = (p_i - c) / |p_i - c|``,
  ``w_i = (v_i x v_{i+1}) / |v_i x v_{i+1}|``; eq. (16): ``lambda_i = up . w_i``.

Sign of ``lambda_i`` (derivation). Write ``r_i = p_i - c`` and split each vector into its
part along ``up`` and its horizontal part ``r_i^h``. The vertical parts drop out of the
triple product, so ``up . (r_i x r_{i+1}) = up . (r_i^h x r_{i+1}^h)``: twice the signed
area, seen from above, of the triangle (CoM projection, ``p_i``, ``p_{i+1}``). With the
counter-clockwise order this is positive exactly when the CoM's vertical line passes on
the interior side of edge ``i``, zero when it passes through the edge's line (the CoM lies
in a vertical plane through the edge: on the verge of tipping about it), negative outside.
``w_i`` is the unit normal of the plane ``pi_i`` through the CoM and edge ``i``, so
``lambda_i = sin(angle between up and pi_i)``. For an edge perpendicular to ``up``
(contacts at one height) that angle is the rotation about the edge that brings the CoM
above it, the tip-over angle ``theta_i``; in general ``lambda_i = cos(eps_i) sin(theta_i)``
with ``eps_i`` the edge's inclination from the horizontal (``cos eps_i = |P_i up|``,
``P_i`` the projector orthogonal to the edge) and ``theta_i`` the force-angle of
:func:`force_angle` under gravity alone. For a square of half-side ``a`` with the CoM at
height ``h`` above its centre, ``lambda_i = a / sqrt(a^2 + h^2)``: it tends to 1 as
``h -> 0`` (the most stable case of the paper) and to 0 as ``h -> inf``.

Aggregates. The paper's ``Lambda_to = 1 - prod_i lambda_i`` (text after eq. 16) is kept as
printed for the optimisation cost, but it cannot tell stable from unstable: two negative
``lambda_i`` (the CoM outside two edges) give a positive product, the same score as a
stable stance. What is constrained and reported is ``margin = min_i lambda_i``, which is
negative as soon as one edge is violated.

Rates. :func:`stability_rates` gives ``d lambda / dt = D @ (v_B, qj_dot)`` with the columns
of :meth:`KinematicsModel.end_jacobian`. Because ``qj`` integrates linearly (revolute and
prismatic joints), the joint columns of ``D`` are also the gradient of ``lambda`` with
respect to the joint *positions*, ``d lambda / d qj = D[:, 6:]``: the controller uses them
for the null-space term of eq. (12)/(17).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from hybrid_qp.exceptions import StabilityError
from hybrid_qp.geometry import cross3
from hybrid_qp.robot.model import KinematicsModel

__all__ = [
    "StabilityError",
    "TipOver",
    "TipOverGradients",
    "StabilityRates",
    "ForceAngle",
    "up_in_body",
    "checked_up_in_body",
    "paper_gravity",
    "support_order",
    "checked_support_order",
    "tip_over",
    "tip_margins",
    "support_margins",
    "tip_over_gradients",
    "support_points",
    "stability_rates",
    "check_contact_legs",
    "force_angle",
]

_E_Z = np.array([0.0, 0.0, 1.0])
_DEGENERATE = 1e-12


# ---------------------------------------------------------------------------- helpers
def _vector(x: object, name: str, length: int = 3) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise StabilityError(f"{name}: expected {length} numbers, got {x!r}", name, x) from exc
    if a.shape != (length,) or not np.all(np.isfinite(a)):
        raise StabilityError(f"{name}: expected {length} finite numbers, got {x!r}", name, x)
    return a


def _contacts(x: object) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise StabilityError(f"contacts_B: expected an (m, 3) array, got {x!r}", "contacts_B",
                             x) from exc
    if a.ndim != 2 or a.shape[1] != 3 or not np.all(np.isfinite(a)):
        raise StabilityError(f"contacts_B: expected a finite (m, 3) array, got shape "
                             f"{a.shape}", "contacts_B", x)
    if a.shape[0] < 3:
        raise StabilityError(f"contacts_B: a support polygon needs m >= 3 contacts, got "
                             f"m = {a.shape[0]}", "contacts_B", x)
    return a


def _unit(x: object, name: str) -> tuple[np.ndarray, float]:
    a = _vector(x, name)
    n = float(np.linalg.norm(a))
    if n < _DEGENERATE:
        raise StabilityError(f"{name}: zero vector {a.tolist()}", name, x)
    return a / n, n


def _cyclic_products_except(values: np.ndarray) -> np.ndarray:
    """``out[i] = prod_{j != i} values[j]`` without dividing (values may be 0)."""
    m = len(values)
    prefix = np.ones(m + 1)
    suffix = np.ones(m + 1)
    for i in range(m):
        prefix[i + 1] = prefix[i] * values[i]
        suffix[m - 1 - i] = suffix[m - i] * values[m - 1 - i]
    return prefix[:m] * suffix[1:]


# ---------------------------------------------------------------------------- eq. (15)
def up_in_body(R_world_B: ArrayLike | pin.SE3) -> np.ndarray:
    """World vertical ``+z_W`` expressed in B: ``up_B = R_world_B^T e_z``, shape ``(3,)``.

    With our ``rpy`` convention ``R = Rz(yaw) Ry(pitch) Rx(roll)`` and roll ``a``, pitch
    ``b``: ``R^T e_z = Rx(a)^T Ry(b)^T e_z = Rx(a)^T (-sin b, 0, cos b)``, i.e.

        up_B = (-sin b, sin a cos b, cos a cos b)       (independent of yaw)

    The paper's eq. (15) prints ``g = (sin b, -sin a cos b, cos a cos b)``: the same vector
    with the horizontal components negated, ``g(a, b) = diag(-1, -1, 1) up_B(a, b) =
    up_B(-a, -b) = Rx(a) Ry(b) e_z``. It is the world vertical in B for the opposite sign
    of the angles (equivalently, ``R_world_B = (Rx(a) Ry(b))^T``). Under our convention a
    positive pitch (nose down) makes ``up_B`` lean backwards (``-x_B``), so ``up_B`` is what
    eq. (16) needs for ``lambda_i > 0`` inside and ``lambda_i = 1`` the most stable case;
    :func:`paper_gravity` evaluates the printed formula for comparison.

    Args:
        R_world_B: Body orientation in the world, ``(3, 3)`` (or a ``pin.SE3``).

    Returns:
        Unit vector ``(3,)`` in B.
    """
    R = _rotation(R_world_B)
    return R.T @ _E_Z


def checked_up_in_body(R_world_B: np.ndarray) -> np.ndarray:
    """:func:`up_in_body` of a ``(3, 3)`` rotation array the caller vouches for (no check):
    the closed loop's plant state."""
    return R_world_B.T @ _E_Z


def paper_gravity(roll: float, pitch: float) -> np.ndarray:
    """The paper's printed eq. (15): ``(sin b, -sin a cos b, cos a cos b)`` [a=roll, b=pitch].

    Kept for reference and tests; equal to ``up_in_body`` at ``(-roll, -pitch)``.
    """
    a, b = float(roll), float(pitch)
    return np.array([np.sin(b), -np.sin(a) * np.cos(b), np.cos(a) * np.cos(b)])


def _rotation(R_world_B: object) -> np.ndarray:
    R = R_world_B.rotation if isinstance(R_world_B, pin.SE3) else R_world_B
    try:
        R = np.asarray(R, dtype=float)
    except (TypeError, ValueError) as exc:
        raise StabilityError(f"R_world_B: expected a 3x3 rotation, got {R_world_B!r}",
                             "R_world_B", R_world_B) from exc
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise StabilityError(f"R_world_B: expected a finite 3x3 rotation, got shape {R.shape}",
                             "R_world_B", R_world_B)
    err = float(np.max(np.abs(R.T @ R - np.eye(3))))
    if err > 1e-6 or np.linalg.det(R) < 0.0:
        raise StabilityError(f"R_world_B: not a rotation (|R^T R - I| = {err:.3g}, "
                             f"det = {np.linalg.det(R):.3g})", "R_world_B", R_world_B)
    return R


# ---------------------------------------------------------------------------- ordering
def support_order(contacts_B: ArrayLike, up_B: ArrayLike) -> np.ndarray:
    """Counter-clockwise order (about ``up_B``) of the contacts around their centroid.

    Args:
        contacts_B: Contact points ``(m, 3)`` [m] in B, ``m >= 3``.
        up_B: World vertical in B ``(3,)`` (normalised here).

    Returns:
        ``order (m,)``: indices into ``contacts_B``; the cycle starts at the lowest index,
        so contacts already given counter-clockwise come back as ``0, 1, ..., m-1``.
    """
    P = _contacts(contacts_B)
    u, _ = _unit(up_B, "up_B")
    return checked_support_order(P, u)


def checked_support_order(P: np.ndarray, u: np.ndarray) -> np.ndarray:
    """:func:`support_order` of already-checked input: ``P`` a finite (m >= 3, 3) float array,
    ``u`` a unit (3,) float vector (the hot path of the generated engine)."""
    return np.array(_order(P.tolist(), u.tolist()), dtype=int)


def _order(P: list[list[float]], u: list[float]) -> list[int]:
    """:func:`support_order` on lists: ``P`` (m, 3) rows, ``u`` the unit up (3,)."""
    ux, uy, uz = u
    # e1 = u x (e_z, or e_x near vertical) normalised, e2 = u x e1 (cross3's arithmetic):
    # (e1, e2, u) right-handed, so the angle grows counter-clockwise about u
    if abs(uz) < 0.9:
        ax, ay, az = uy * 1.0 - uz * 0.0, uz * 0.0 - ux * 1.0, ux * 0.0 - uy * 0.0
    else:
        ax, ay, az = uy * 0.0 - uz * 0.0, uz * 1.0 - ux * 0.0, ux * 0.0 - uy * 1.0
    n = math.sqrt(ax * ax + ay * ay + az * az)
    ax, ay, az = ax / n, ay / n, az / n
    bx, by, bz = uy * az - uz * ay, uz * ax - ux * az, ux * ay - uy * ax
    m = len(P)
    cx, cy, cz = P[0]
    for px, py, pz in P[1:]:
        cx += px
        cy += py
        cz += pz
    cx, cy, cz = cx / m, cy / m, cz / m
    angle = []
    for px, py, pz in P:
        dx, dy, dz = px - cx, py - cy, pz - cz
        angle.append(math.atan2(dx * bx + dy * by + dz * bz, dx * ax + dy * ay + dz * az))
    order = sorted(range(m), key=angle.__getitem__)  # stable: ties by index, as lexsort
    k = order.index(0)  # the cycle starts at the lowest index
    return order[k:] + order[:k]


# ---------------------------------------------------------------------------- eqs. (14), (16)
@dataclass(frozen=True)
class TipOver:
    """The paper's tip-over measure at one instant.

    Attributes:
        lambdas: ``(m,)`` ``lambda_i = up . w_i`` per edge (edge ``i`` = ``edge_legs[i]``);
            ``sin`` of the tip-over angle for a horizontal edge, > 0 stable, 0 on the verge,
            < 0 outside.
        order: ``(m,)`` contact indices in counter-clockwise order (see module docstring).
        Lambda_to: ``1 - prod(lambdas)`` (paper, as printed; used in the cost only).
        margin: ``min(lambdas)`` (constrained and reported).
        edge_legs: ``(m, 2)`` contact indices ``(order[i], order[i+1])`` of each edge.
    """

    lambdas: np.ndarray
    order: np.ndarray
    Lambda_to: float
    margin: float
    edge_legs: np.ndarray

    @property
    def critical(self) -> int:
        """Index of the edge with the smallest ``lambda_i``."""
        return int(np.argmin(self.lambdas))


def _edge_terms(P: np.ndarray, c: np.ndarray, u: np.ndarray, order: np.ndarray) -> dict:
    """Per-edge arrays of :func:`tip_over_gradients` (``lambda_i`` is :func:`_lambdas`')."""
    Q = P[order]
    r = Q - c
    rho = np.linalg.norm(r, axis=1)
    if np.any(rho < _DEGENERATE):
        k = int(order[int(np.argmin(rho))])
        raise StabilityError(f"contacts_B[{k}] coincides with com_B {c.tolist()}",
                             f"contacts_B[{k}]", P[k])
    v = r / rho[:, None]
    v_next = v[_next(len(order))]
    cr = cross3(v, v_next)
    kappa = np.linalg.norm(cr, axis=1)
    if np.any(kappa < _DEGENERATE):
        i = int(np.argmin(kappa))
        raise StabilityError(
            f"edge ({int(order[i])}, {int(order[(i + 1) % len(order)])}) is degenerate: the "
            "CoM lies on the line through its contacts (|v_i x v_i+1| = "
            f"{kappa[i]:.3g})", "com_B", c)
    w = cr / kappa[:, None]
    return {"rho": rho, "v": v, "v_next": v_next, "kappa": kappa, "w": w}


def _next(m: int) -> np.ndarray:
    """``(1, 2, ..., m - 1, 0)``: edge ``i``'s second contact, as a position in the order."""
    nxt = np.arange(1, m + 1)
    nxt[-1] = 0
    return nxt


def _edges(order: list[int]) -> np.ndarray:
    """``(m, 2)`` contact indices ``(order[i], order[i + 1])`` of each edge (cyclic)."""
    return np.array([order, order[1:] + order[:1]], dtype=int).T.copy()


def _lambdas(P: list[list[float]], c: list[float], u: list[float],
             order: list[int]) -> list[float]:
    """Eqs. (14), (16) on lists: ``lambda_i`` of edge ``(order[i], order[i + 1])``.

    ``P`` (m, 3) contact rows, ``c`` the CoM (3,), ``u`` the unit up (3,), all in B.

    Raises:
        StabilityError: a contact at the CoM, or the CoM on an edge's line.
    """
    cx, cy, cz = c
    V = []
    rho = []
    for k in order:
        px, py, pz = P[k]
        rx, ry, rz = px - cx, py - cy, pz - cz
        n = math.sqrt(rx * rx + ry * ry + rz * rz)
        rho.append(n)
        V.append((rx / n, ry / n, rz / n) if n >= _DEGENERATE else (math.nan,) * 3)
    if min(rho) < _DEGENERATE:
        k = order[rho.index(min(rho))]
        raise StabilityError(f"contacts_B[{k}] coincides with com_B {list(c)}",
                             f"contacts_B[{k}]", np.array(P[k]))
    ux, uy, uz = u
    m = len(order)
    lam = []
    kappa = []
    for i in range(m):
        ax, ay, az = V[i]
        bx, by, bz = V[(i + 1) % m]
        wx, wy, wz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
        n = math.sqrt(wx * wx + wy * wy + wz * wz)
        kappa.append(n)
        lam.append((wx / n) * ux + (wy / n) * uy + (wz / n) * uz if n >= _DEGENERATE
                   else math.nan)
    if min(kappa) < _DEGENERATE:
        i = kappa.index(min(kappa))
        raise StabilityError(
            f"edge ({order[i]}, {order[(i + 1) % m]}) is degenerate: the CoM lies on the "
            f"line through its contacts (|v_i x v_i+1| = {kappa[i]:.3g})", "com_B",
            np.array(c))
    return lam


def _product(values: list[float]) -> float:
    out = values[0]
    for v in values[1:]:
        out *= v
    return out


def tip_over(contacts_B: ArrayLike, com_B: ArrayLike, up_B: ArrayLike) -> TipOver:
    """Eqs. (14)-(16): ``lambda_i`` per support edge, ``Lambda_to`` and the margin.

    Args:
        contacts_B: Contact points ``(m, 3)`` [m] in B, ``m >= 3`` (the legs in contact).
        com_B: Centre of mass ``(3,)`` [m] in B.
        up_B: World vertical in B ``(3,)`` (:func:`up_in_body`; normalised here).

    Returns:
        A :class:`TipOver`.

    Raises:
        StabilityError: ``m < 3``, non-finite input, a zero ``up_B``, a contact at the CoM,
            or an edge whose line passes through the CoM (``w_i`` undefined).
    """
    P = _contacts(contacts_B).tolist()
    c = _vector(com_B, "com_B").tolist()
    u = _unit(up_B, "up_B")[0].tolist()
    order = _order(P, u)
    lam = _lambdas(P, c, u, order)
    return TipOver(lambdas=np.array(lam), order=np.array(order, dtype=int),
                   Lambda_to=1.0 - _product(lam), margin=min(lam), edge_legs=_edges(order))


def tip_margins(contacts_B: np.ndarray, com_B: np.ndarray, up_B: np.ndarray
                ) -> tuple[float, float]:
    """``(margin, Lambda_to)`` of :func:`tip_over`, with its arithmetic but without its
    per-edge arrays: the closed loop's monitoring. ``contacts_B`` an (m, 3) array, ``com_B``
    and ``up_B`` (3,) arrays; bad input raises :func:`tip_over`'s error."""
    try:
        P, c, u = contacts_B.tolist(), com_B.tolist(), _unit_list(up_B)
        lam = _lambdas(P, c, u, _order(P, u))
        if math.isfinite(sum(lam)):  # else non-finite input: min() would skip a NaN
            return min(lam), 1.0 - _product(lam)
    except (StabilityError, ValueError, ZeroDivisionError):
        pass
    tip = tip_over(contacts_B, com_B, up_B)  # the checked path names the bad input
    return tip.margin, tip.Lambda_to


def support_margins(contacts_B: np.ndarray, com_B: np.ndarray, up_B: np.ndarray,
                    mass: float, g: float = 9.81) -> tuple[float, float, float]:
    """``(margin, Lambda_to, force-angle margin)``: :func:`tip_margins` and the ``margin``
    of :func:`force_angle` under gravity alone, on one contact order and with those
    functions' arithmetic. Input as :func:`tip_margins`, ``mass`` [kg] and ``g``
    [m/s^2] as :func:`force_angle`'s; bad input raises their errors."""
    try:
        P, c, u = contacts_B.tolist(), com_B.tolist(), _unit_list(up_B)
        order = _order(P, u)
        lam = _lambdas(P, c, u, order)
        s = -float(mass) * float(g)
        f = [s * u[0], s * u[1], s * u[2]]
        f_norm = math.sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2])
        thetas = _thetas(P, c, f, order)
        if (mass > 0.0 and g >= 0.0 and f_norm >= _DEGENERATE
                and math.isfinite(sum(lam) + sum(thetas) + f_norm)):
            return min(lam), 1.0 - _product(lam), min(thetas) * f_norm
    except (StabilityError, ValueError, ZeroDivisionError):
        pass
    # the checked paths name the bad input
    return (*tip_margins(contacts_B, com_B, up_B),
            force_angle(contacts_B, com_B, up_B, mass, g).margin)


def _unit_list(up: np.ndarray) -> list[float]:
    """``up / |up|`` as a list (:func:`_unit`'s arithmetic; no check)."""
    ux, uy, uz = up.tolist()
    n = math.sqrt(ux * ux + uy * uy + uz * uz)
    return [ux / n, uy / n, uz / n]


@dataclass(frozen=True)
class TipOverGradients:
    """Analytic gradients of :func:`tip_over` (edges in ``tip.order``; contacts by input index).

    Attributes:
        tip: The measure itself.
        d_contacts: ``(m, m, 3)``: ``[i, k]`` = ``d lambda_i / d contacts_B[k]`` [1/m].
        d_com: ``(m, 3)``: ``d lambda_i / d com_B`` [1/m].
        d_up: ``(m, 3)``: ``d lambda_i / d up_B`` (of the normalised ``up``, so orthogonal to
            ``up_B`` when ``|up_B| = 1``).
        dLambda_contacts: ``(m, 3)`` gradient of ``Lambda_to`` w.r.t. each contact.
        dLambda_com: ``(3,)``; dLambda_up: ``(3,)``.
    """

    tip: TipOver
    d_contacts: np.ndarray
    d_com: np.ndarray
    d_up: np.ndarray
    dLambda_contacts: np.ndarray
    dLambda_com: np.ndarray
    dLambda_up: np.ndarray


def tip_over_gradients(contacts_B: ArrayLike, com_B: ArrayLike,
                       up_B: ArrayLike) -> TipOverGradients:
    """Gradients of ``lambda_i`` and ``Lambda_to`` w.r.t. contacts, CoM and ``up``.

    With ``r = p - c``, ``v = r/|r|``, ``s = v_i x v_{i+1}``, ``w = s/|s|`` and
    ``g = (u - lambda w)/|s|`` (``u`` the unit up):

    * ``d lambda / d p_i = (I - v_i v_i^T)(v_{i+1} x g) / |r_i|``,
    * ``d lambda / d p_{i+1} = (I - v_{i+1} v_{i+1}^T)(g x v_i) / |r_{i+1}|``,
    * ``d lambda / d c = -(both)``, ``d lambda / d up = (w - lambda u) / |up|``;
    * ``d Lambda_to = -sum_i (prod_{j != i} lambda_j) d lambda_i``.

    Valid wherever the contact order does not change (it is piecewise constant).

    Args:
        contacts_B: ``(m, 3)`` [m] in B. com_B: ``(3,)`` [m] in B. up_B: ``(3,)``.

    Returns:
        A :class:`TipOverGradients`.
    """
    P = _contacts(contacts_B)
    c = _vector(com_B, "com_B")
    u, u_norm = _unit(up_B, "up_B")
    P_l, u_l = P.tolist(), u.tolist()
    order_l = _order(P_l, u_l)
    lam = np.array(_lambdas(P_l, c.tolist(), u_l, order_l))  # the values of tip_over
    order = np.array(order_l, dtype=int)
    t = _edge_terms(P, c, u, order)
    m = len(P)
    w, v, v_next, rho, kappa = t["w"], t["v"], t["v_next"], t["rho"], t["kappa"]
    g = (u[None, :] - lam[:, None] * w) / kappa[:, None]
    a = cross3(v_next, g)
    b = cross3(g, v)
    d_ri = (a - v * np.sum(v * a, axis=1, keepdims=True)) / rho[:, None]
    rho_next = rho[_next(m)]
    d_rj = (b - v_next * np.sum(v_next * b, axis=1, keepdims=True)) / rho_next[:, None]
    d_contacts = np.zeros((m, m, 3))
    for i in range(m):
        d_contacts[i, order[i]] += d_ri[i]
        d_contacts[i, order[(i + 1) % m]] += d_rj[i]
    d_com = -(d_ri + d_rj)
    d_up = (w - lam[:, None] * u[None, :]) / u_norm
    weights = -_cyclic_products_except(lam)
    tip = TipOver(lambdas=lam, order=order, Lambda_to=1.0 - _product(lam.tolist()),
                  margin=float(np.min(lam)), edge_legs=_edges(order_l))
    return TipOverGradients(
        tip=tip, d_contacts=d_contacts, d_com=d_com, d_up=d_up,
        dLambda_contacts=np.einsum("i,ikx->kx", weights, d_contacts),
        dLambda_com=weights @ d_com, dLambda_up=weights @ d_up)


# ---------------------------------------------------------------------------- model chain rule
def check_contact_legs(model: KinematicsModel, contact_legs: Sequence[int]) -> list[int]:
    """``contact_legs`` as a list after checking: >= 3 distinct indices into ``model.legs``."""
    legs = [int(k) for k in contact_legs]
    n = len(model.legs)
    if len(legs) < 3:
        raise StabilityError(f"contact_legs: need >= 3 legs in contact, got {list(legs)}",
                             "contact_legs", contact_legs)
    if len(set(legs)) != len(legs) or any(k < 0 or k >= n for k in legs):
        raise StabilityError(f"contact_legs: expected distinct indices into model.legs "
                             f"(0..{n - 1}), got {list(contact_legs)}", "contact_legs",
                             contact_legs)
    return legs


def support_points(model: KinematicsModel, qj: ArrayLike,
                   contact_legs: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """Contacts (origins of ``"<limb>/end"``) and CoM in B.

    Args:
        model: The kinematics model.
        qj: Joint vector ``(n_joints,)``.
        contact_legs: Indices into ``model.legs`` of the legs in contact.

    Returns:
        ``(contacts_B (m, 3), com_B (3,))`` [m].
    """
    legs = check_contact_legs(model, contact_legs)
    q = _vector(qj, "qj", model.n_joints)
    P = np.array(model.frame_positions([model.legs[k].end_frame for k in legs], q))
    return P, model.com(q)


@dataclass(frozen=True)
class StabilityRates:
    """Tip-over measure of a model state and its rate Jacobians.

    Attributes:
        tip: :class:`TipOver`; its contact indices refer to positions in ``legs``.
        legs: ``(m,)`` indices into ``model.legs`` of the contacts, as given.
        edge_legs: ``(m, 2)`` indices into ``model.legs`` of each edge's two legs.
        D: ``(m, 6 + n_joints)``: ``d lambda / dt = D @ (v_B, qj_dot)``; the joint columns
            ``D[:, 6:]`` are also ``d lambda / d qj`` [1/rad or 1/m].
        dLambda: ``(6 + n_joints,)``: the same for ``Lambda_to``.
    """

    tip: TipOver
    legs: np.ndarray
    edge_legs: np.ndarray
    D: np.ndarray
    dLambda: np.ndarray

    @property
    def lambdas(self) -> np.ndarray:
        return self.tip.lambdas

    @property
    def margin(self) -> float:
        return self.tip.margin

    @property
    def Lambda_to(self) -> float:
        return self.tip.Lambda_to


def stability_rates(model: KinematicsModel, qj: ArrayLike, R_world_B: ArrayLike | pin.SE3,
                    contact_legs: Sequence[int]) -> StabilityRates:
    """``lambda_i``, ``Lambda_to`` and their rates along ``(v_B, qj_dot)``.

    Chain rule, all in B: the contacts ``p_i^B`` (leg-end frame origins) and the CoM depend
    on the joints only, ``d p_i^B / d qj = R_B_Ei J_lin,local[:, joints]`` and
    ``d com_B / d qj`` = the joint columns of :meth:`KinematicsModel.com_jacobian` with the
    base at the identity; ``up_B = R^T e_z`` moves with the body's angular velocity ``w_B``
    only, ``d up_B / dt = up_B x w_B``, so ``d lambda / dt`` along ``w_B`` is
    ``(d lambda / d up) x up_B``. The body's linear velocity changes nothing in B (its
    columns of ``D`` are zero). Joint columns of ``D`` equal ``d lambda / d qj``.

    Args:
        model: The kinematics model.
        qj: Joint vector ``(n_joints,)``.
        R_world_B: Body orientation ``(3, 3)`` (or a ``pin.SE3``).
        contact_legs: Indices into ``model.legs`` of the legs in contact (``>= 3``).

    Returns:
        A :class:`StabilityRates`.
    """
    legs = check_contact_legs(model, contact_legs)
    q = _vector(qj, "qj", model.n_joints)
    up = up_in_body(R_world_B)
    n = model.n_joints
    P = np.zeros((len(legs), 3))
    J_p = np.zeros((len(legs), 3, n))
    for k, leg in enumerate(legs):
        frame = model.legs[leg].end_frame
        T_B_E = model.frame_pose(frame, q)
        P[k] = T_B_E.translation
        # LOCAL Jacobian of "<limb>/end" (as end_jacobian), linear rows rotated into B
        J_p[k] = T_B_E.rotation @ model.frame_jacobian(frame, q)[:3, 6:]
    c = model.com(q)
    J_c = model.com_jacobian(q)[:, 6:]
    gr = tip_over_gradients(P, c, up)
    m = len(legs)
    D = np.zeros((m, 6 + n))
    D[:, 3:6] = cross3(gr.d_up, up[None, :])
    D[:, 6:] = np.einsum("ikx,kxj->ij", gr.d_contacts, J_p) + gr.d_com @ J_c
    dLambda = np.zeros(6 + n)
    dLambda[3:6] = cross3(gr.dLambda_up, up)
    dLambda[6:] = np.einsum("kx,kxj->j", gr.dLambda_contacts, J_p) + gr.dLambda_com @ J_c
    leg_arr = np.array(legs, dtype=int)
    return StabilityRates(tip=gr.tip, legs=leg_arr, edge_legs=leg_arr[gr.tip.edge_legs],
                          D=D, dLambda=dLambda)


# ---------------------------------------------------------------------------- force-angle
@dataclass(frozen=True)
class ForceAngle:
    """Force-angle stability measure (Papadopoulos & Rey, ICRA 1996).

    Attributes:
        betas: ``(m,)`` ``beta_i = theta_i |f_r|`` [N rad] per edge (edges as in :class:`TipOver`).
        thetas: ``(m,)`` signed angles ``theta_i`` [rad], > 0 stable, 0 on the verge.
        order: ``(m,)`` counter-clockwise contact order; edge_legs: ``(m, 2)``.
        f_r: ``(3,)`` net force on the CoM [N] in B.
        margin: ``min_i beta_i`` [N rad].
    """

    betas: np.ndarray
    thetas: np.ndarray
    order: np.ndarray
    edge_legs: np.ndarray
    f_r: np.ndarray
    margin: float


def force_angle(contacts_B: ArrayLike, com_B: ArrayLike, up_B: ArrayLike, mass: float,
                g: float = 9.81, extra_force: ArrayLike | None = None) -> ForceAngle:
    """Force-angle stability measure of Papadopoulos & Rey (ICRA 1996).

    Net force on the CoM ``f_r = -mass g up + extra_force`` (no moment term: quasi-static,
    no applied couple). For edge ``i`` (counter-clockwise, ``p_i -> p_{i+1}``):

        a_i = (p_{i+1} - p_i)/|.|,  P_i = I - a_i a_i^T,
        l_i = P_i (p_{i+1} - c)      (normal from the CoM to the tipover axis),
        f_i = P_i f_r                 (force component normal to the axis),
        theta_i = atan2((l^_i x f^_i) . a_i, f^_i . l^_i),   beta_i = theta_i |f_r|.

    ``atan2`` gives the paper's ``sigma_i acos(f^_i . l^_i)`` with ``sigma_i = +1`` (stable)
    when ``f_i`` passes on the interior side of the axis: ``l^ x f^`` is parallel to ``a``,
    so its component along ``a`` is the signed sine. With the contacts numbered clockwise
    ``a_i`` flips and the same rule reads ``sigma_i = +1`` iff ``(l^_i x f^_i) . a_i < 0``.
    A force along the axis (``f_i = 0``) gives ``theta_i = 0``. Under gravity alone
    ``theta_i`` is the tip-over angle about edge ``i`` and ``lambda_i = |P_i up| sin(theta_i)``
    (:func:`tip_over`). The later variant that also weights by the distance ``|d_i|``
    (Papadopoulos & Rey 2000) is not used.

    Args:
        contacts_B: ``(m, 3)`` [m] in B, ``m >= 3``.
        com_B: ``(3,)`` [m] in B.
        up_B: World vertical in B ``(3,)`` (normalised here).
        mass: Total mass [kg], > 0.
        g: Gravity [m/s^2], >= 0.
        extra_force: Additional force on the CoM ``(3,)`` [N] in B (e.g. ``-mass * a``).

    Returns:
        A :class:`ForceAngle`.

    Raises:
        StabilityError: bad input, a zero net force, or the CoM on a tipover axis.
    """
    P = _contacts(contacts_B)
    c = _vector(com_B, "com_B")
    u, _ = _unit(up_B, "up_B")
    if not np.isfinite(mass) or mass <= 0.0:
        raise StabilityError(f"mass: expected a positive mass [kg], got {mass!r}", "mass", mass)
    if not np.isfinite(g) or g < 0.0:
        raise StabilityError(f"g: expected gravity >= 0 [m/s^2], got {g!r}", "g", g)
    f_r = -float(mass) * float(g) * u
    if extra_force is not None:
        f_r = f_r + _vector(extra_force, "extra_force")
    f_norm = float(np.linalg.norm(f_r))
    if f_norm < _DEGENERATE:
        culprit = ("g", g) if extra_force is None else ("extra_force", extra_force)
        raise StabilityError(f"net force on the CoM is zero: {f_r.tolist()}", *culprit)
    order = _order(P.tolist(), u.tolist())
    thetas = _thetas(P.tolist(), c.tolist(), f_r.tolist(), order, com_B)
    betas = [t * f_norm for t in thetas]
    return ForceAngle(betas=np.array(betas), thetas=np.array(thetas),
                      order=np.array(order, dtype=int), edge_legs=_edges(order), f_r=f_r,
                      margin=min(betas))


def _thetas(P: list[list[float]], c: list[float], f: list[float], order: list[int],
            com_B: object = None) -> list[float]:
    """The force angles ``theta_i`` [rad] of :func:`force_angle` on lists: ``P`` (m, 3)
    contact rows, ``c`` the CoM (3,), ``f`` the net force (3,) [N], all in B; edge ``i`` is
    ``(order[i], order[i + 1])``. ``com_B``: the value an error names (default ``c``).

    Raises:
        StabilityError: two contacts of an edge coincide, or the CoM is on its axis.
    """
    cx, cy, cz = c
    fx, fy, fz = f
    m = len(order)
    out = []
    for i in range(m):
        qx, qy, qz = P[order[i]]
        nx, ny, nz = P[order[(i + 1) % m]]
        ex, ey, ez = nx - qx, ny - qy, nz - qz
        L = math.sqrt(ex * ex + ey * ey + ez * ez)
        if L < _DEGENERATE:
            raise StabilityError(f"contacts_B[{order[i]}] and contacts_B[{order[(i + 1) % m]}]"
                                 " coincide", "contacts_B", np.array(P[order[i]]))
        ax, ay, az = ex / L, ey / L, ez / L
        # proj = I - a a^T (np.eye - np.outer), applied to (p_next - c) and to f
        p00, p01, p02 = 1.0 - ax * ax, 0.0 - ax * ay, 0.0 - ax * az
        p10, p11, p12 = 0.0 - ay * ax, 1.0 - ay * ay, 0.0 - ay * az
        p20, p21, p22 = 0.0 - az * ax, 0.0 - az * ay, 1.0 - az * az
        dx, dy, dz = nx - cx, ny - cy, nz - cz
        lx = p00 * dx + p01 * dy + p02 * dz
        ly = p10 * dx + p11 * dy + p12 * dz
        lz = p20 * dx + p21 * dy + p22 * dz
        ln = math.sqrt(lx * lx + ly * ly + lz * lz)
        if ln < _DEGENERATE:
            raise StabilityError(f"com_B {list(c)} lies on the tipover axis "
                                 f"({order[i]}, {order[(i + 1) % m]})", "com_B",
                                 np.array(c) if com_B is None else com_B)
        gx = p00 * fx + p01 * fy + p02 * fz
        gy = p10 * fx + p11 * fy + p12 * fz
        gz = p20 * fx + p21 * fy + p22 * fz
        lx, ly, lz = lx / ln, ly / ln, lz / ln
        sin = (ly * gz - lz * gy) * ax + (lz * gx - lx * gz) * ay + (lx * gy - ly * gx) * az
        out.append(math.atan2(sin, gx * lx + gy * ly + gz * lz))
    return out
