"""The parallel-jaw hand as the box sees it, and how far it may turn about its closing axis.

Fingers that close on two parallel faces keep the same contacts when the hand turns about the
line through them (the closing axis, gripper y): the pads stay in the planes perpendicular to
that axis. Only the rest of the hand hitting the box, or the table the box stands on, bounds
the turn. This module gives that bound in closed form for one chart of the admissible set
(:mod:`.grasp_set`: a face, a roll step, and the translations of the tool point).

Hand model (``gripper`` block of an object file, gripper frame, z = approach axis, origin the
tool point between the fingertips). Behind the fingertips, from ``z = −L`` (``L =
finger_length``, tool point to palm) to ``z = −L_t`` (``L_t = L + hand_length``), the hand is
a block of extent ``p_x`` along gripper x and ``p_y`` along y (``palm``). The fingers run from
the palm to the tool point in the two contact planes; they touch the closing faces and are
taken as thin (a pad wider than the face it closes on is not modelled).

Turn. With ``R = R₀ R_z(φ) R_y(ψ)`` (:mod:`.grasp_set`), write ``m = R₀ R_z(φ) e_x`` (in the
face plane, perpendicular to the closing axis) and ``n`` the face's outward normal. Then

    x_g = cos ψ m + sin ψ n,     z_g = sin ψ m − cos ψ n,

so a point ``x x_g + z z_g`` of the hand is at height ``x sin ψ − z cos ψ`` over the tool
point, along ``n``.

(a) The box. The hand stays clear of the box if it stays on the outer side of the face plane.
Its lowest point is a palm corner, at height ``d + L cos ψ − (p_x/2)|sin ψ|`` (``d`` the
standoff, |ψ| ≤ π/2), so for every standoff of the chart, ``d ≥ d_min``:

    L cos ψ − (p_x/2)|sin ψ| ≥ −d_min  ⇔  |ψ| ≤ acos(−d_min / ρ) − δ,
    ρ = √(L² + (p_x/2)²),  δ = atan2(p_x/2, L).

This is sufficient. It is also necessary where the lowest corner is over the face at the
worst translation (the tool point at the far edge of the face from where the hand leans):
then just past the bound the corner enters the box. The test suite checks both against a
brute-force sample of the hand.

(b) The table. With the box resting on its face ``σ`` (outward normal σ, ``support``), no
point of the hand's axis ``t + z z_g``, ``z ∈ [−L_t, 0]``, may go past the table plane
``x·σ = h_σ`` (half the box's extent along σ): for every translation ``t`` of the chart,

    max_t (t·σ) + L_t max(0, −z_g·σ) ≤ h_σ,
    −z_g·σ = (n·σ) cos ψ − (m·σ) sin ψ = r cos(ψ + β),  r = |(n·σ, m·σ)|, β = atan2(m·σ, n·σ),

so ``r cos(ψ + β) ≤ κ = (h_σ − max_t t·σ)/L_t``: outside the arc ``|ψ + β| < acos(κ/r)``.
The hand's width is not part of (b): a face whose tool point may come within half the palm
of the table already puts the palm there unturned, which the old set allowed too.

The chart's turn range is the interval around ψ = 0 where (a) and (b) hold.
"""
from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Hand:
    """The hand's block behind the fingers (module docstring), in metres."""

    finger_length: float
    """``L``: tool point to the palm along the approach axis."""
    palm: tuple[float, float]
    """``(p_x, p_y)``: the block's extent along gripper x and y."""
    hand_length: float
    """The block's length behind the palm: the hand reaches ``L + hand_length`` behind the tool point."""

    def __post_init__(self) -> None:
        if not (self.finger_length > 0 and self.hand_length > 0 and min(self.palm) > 0):
            raise ValueError(f"hand extents must be > 0, got {self}")

    @property
    def reach(self) -> float:
        """``L_t``: how far behind the tool point the hand ends."""
        return self.finger_length + self.hand_length

    def face_bound(self, deepest_standoff: float) -> float:
        """Largest ``|ψ|`` for which the hand stays out of the face plane at every standoff
        ``≥ deepest_standoff`` ((a)); ``ValueError`` if the palm reaches the face unturned."""
        half = 0.5 * self.palm[0]
        rho, delta = math.hypot(self.finger_length, half), math.atan2(half, self.finger_length)
        depth = -deepest_standoff
        if depth > self.finger_length:
            raise ValueError(f"standoff {deepest_standoff:g} puts the palm (finger_length "
                             f"{self.finger_length:g}) into the box")
        return min(math.pi / 2, max(0.0, math.acos(max(-1.0, depth / rho)) - delta))  # 0 when depth = L


def support_interval(normal_component: float, lateral_component: float, kappa: float) -> tuple[float, float]:
    """Interval of ψ around 0 with ``r cos(ψ + β) ≤ κ`` ((b) of the module docstring;
    ``normal_component = n·σ``, ``lateral_component = m·σ``); ψ = 0 must satisfy it."""
    if normal_component > kappa:
        raise ValueError(f"ψ = 0 is not allowed: n·σ = {normal_component:g} > κ = {kappa:g}")
    r = math.hypot(normal_component, lateral_component)
    if kappa >= r:
        return (-math.pi, math.pi)
    beta, gamma = math.atan2(lateral_component, normal_component), math.acos(kappa / r)
    # the forbidden arc is ψ + β ∈ (−γ, γ) mod 2π; 0 lies in the allowed arc [γ − β, 2π − γ − β] + 2πk
    lo = gamma - beta
    lo -= 2 * math.pi * math.ceil(lo / (2 * math.pi))  # the k that puts lo ≤ 0
    hi = lo + 2 * math.pi - 2 * gamma
    return (lo, hi)
