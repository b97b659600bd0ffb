"""The momentum-form disturbance observer with a constant per-joint bandwidth (docs/controller.md 8f),
selected by ``controller.observer.kind: momentum``: the paper's eq. 5, D_hat' = D_NL (D - D_hat), with
D_NL = diag(w) instead of lam L M0^-1.

Over one sample interval [k-1, k] the disturbance the motion implies follows from the generalized momentum
p = M0(q) qd, whose rate is p' = tau + D + C0^T qd - G0 (M0' = C0 + C0^T):

  D_bar = (p_k - p_{k-1}) / T - (tau + C0^T qd - G0)_mid          (8f, the midpoint the mean of both ends)
  D1+ = D1 + (1 - e^{-w T}) (D_bar - D1)                          (8f, exact for D held over the interval)
  D2+ = D2 + (1 - e^{-w T}) (D1+ - D2)                            (8f, the optional second stage)

No acceleration and no inverse of M0: a velocity error dv moves D_bar by M0 dv / T and D_hat by about
w M0 dv, so the noise a quantized velocity brings scales with the joint's inertia, not with a gain that
is the same for the whole arm (with D_NL = lam L M0^-1 one velocity LSB moves D_hat by lam LSB on every
joint whatever M0 is). Stable for any w > 0 at any rate (0 < 1 - e^{-wT} < 1).
"""

from __future__ import annotations

import math

from ndoarm.control.model import Terms, Vec3, bump


def _ctqd_minus_g(t: Terms, cqd: Vec3, qd: Vec3) -> Vec3:
    """C0^T qd - G0 = M0' qd - C0 qd - G0, with M0' qd from M0's closed form (model.py Terms)."""
    v1, v2, v3 = qd
    m11d = t.d2 * v2 + t.d3 * v3
    m22d = -2.0 * t.hb * v3
    m23d = -t.hb * v3
    return (
        m11d * v1 - cqd[0],
        m22d * v2 + m23d * v3 - cqd[1] - t.G2,
        m23d * v2 - cqd[2] - t.G3,
    )


class MomentumObserver:
    """Same interface as :class:`ndoarm.control.observer.NDO` for the discrete controller (``update``,
    ``estimate``, ``reset``); it has no continuous form (the continuous mode runs the paper's observer)."""

    __slots__ = ("a", "d1", "d2", "dbar", "h", "mom", "primed", "second", "w")

    def __init__(self, bandwidth: Vec3, period: float, second_stage: bool = True) -> None:
        if not all(x > 0.0 for x in bandwidth):
            raise ValueError(f"observer bandwidth must be > 0 rad/s, got {bandwidth!r}")
        self.w = tuple(float(x) for x in bandwidth)
        self.a = tuple(1.0 - math.exp(-x * period) for x in self.w)  # eq. 8f
        self.second = second_stage
        self.reset()

    def reset(self, qd: Vec3 = (0.0, 0.0, 0.0), dhat: Vec3 = (0.0, 0.0, 0.0)) -> None:
        """D_hat = dhat (both stages); the next ``update`` only records its sample."""
        self.d1 = self.d2 = (float(dhat[0]), float(dhat[1]), float(dhat[2]))
        self.mom: Vec3 = (0.0, 0.0, 0.0)
        self.h: Vec3 = (0.0, 0.0, 0.0)
        self.dbar: Vec3 | None = None  # the interval just closed: its raw D_bar (8f; the ripple's LMS, 8m)
        self.primed = False

    def shift(self, joint: int, delta: float) -> None:
        """Move the estimate of one joint by delta (both stages), e.g. with the feed-forward (8k)."""
        self.d1, self.d2 = bump(self.d1, joint, delta), bump(self.d2, joint, delta)

    def rebase(self, t: Terms, cqd: Vec3, qd: Vec3) -> None:
        """The model changed (a payload taken, 8q): the last sample's momentum and C0^T qd - G0 again, on
        the new terms t at that sample, so that the next interval closes on one model (no restart)."""
        m11, m22, m23, m33 = t.m11, t.m22, t.m23, t.m33
        v1, v2, v3 = qd
        self.mom = (m11 * v1, m22 * v2 + m23 * v3, m23 * v2 + m33 * v3)
        self.h = _ctqd_minus_g(t, cqd, qd)

    def estimate(self, qd: Vec3 | None = None) -> Vec3:
        return self.d2 if self.second else self.d1

    def update(self, t: Terms, cqd: Vec3, qd: Vec3, tau: Vec3, dt: float) -> None:
        """Take the sample (nominal terms t, C0 qd and qd at it); ``tau`` acted over the interval since
        the previous sample (eq. 8f). ``mass_times`` and ``_ctqd_minus_g`` written out on locals (every
        step; tests/test_momentum.py checks them against the two functions)."""
        m11, m22, m23, m33, d2, d3, hb, g2, g3 = t
        v1, v2, v3 = qd
        mom = (m11 * v1, m22 * v2 + m23 * v3, m23 * v2 + m33 * v3)  # p = M0 qd
        m22d = -2.0 * hb * v3
        m23d = -hb * v3
        h = (  # C0^T qd - G0
            (d2 * v2 + d3 * v3) * v1 - cqd[0],
            m22d * v2 + m23d * v3 - cqd[1] - g2,
            m23d * v2 - cqd[2] - g3,
        )
        self.dbar = None  # (none closed when not primed: a new interval starts here)
        if self.primed:
            pm, ph, a = self.mom, self.h, self.a
            d1 = self.d1
            b0 = (mom[0] - pm[0]) / dt - tau[0] - 0.5 * (h[0] + ph[0])  # D_bar (8f)
            b1 = (mom[1] - pm[1]) / dt - tau[1] - 0.5 * (h[1] + ph[1])
            b2 = (mom[2] - pm[2]) / dt - tau[2] - 0.5 * (h[2] + ph[2])
            self.dbar = (b0, b1, b2)
            n0 = d1[0] + a[0] * (b0 - d1[0])
            n1 = d1[1] + a[1] * (b1 - d1[1])
            n2 = d1[2] + a[2] * (b2 - d1[2])
            self.d1 = (n0, n1, n2)
            if self.second:
                d2_ = self.d2
                self.d2 = (
                    d2_[0] + a[0] * (n0 - d2_[0]),
                    d2_[1] + a[1] * (n1 - d2_[1]),
                    d2_[2] + a[2] * (n2 - d2_[2]),
                )
            else:
                self.d2 = self.d1
        self.primed = True
        self.mom = mom
        self.h = h
