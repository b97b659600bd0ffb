"""The controller's hot path is written out on locals (issue 25 item 4: the cycle's cost); each
written-out piece gives the value of the public functions it stands for bit for bit, on seeded random
inputs including the edges (NaN, signed zeros, values on a cell's bound, infinite limits)."""

from __future__ import annotations

import math
import random

import pytest

from ndoarm.control.base import ArmState, RefSample
from ndoarm.control.controllers import make_controller
from ndoarm.control.feedback import in_cell, in_cells, innovate, predict, predict_pair
from ndoarm.control.model import (
    Terms,
    consts,
    coriolis_times,
    mass_times,
    solve_mass,
    terms,
    terms_cqd,
)
from ndoarm.control.momentum import MomentumObserver, _ctqd_minus_g
from ndoarm.control.reaching import hybrid
from ndoarm.control.surfaces import gftsm
from ndoarm.control.switching import ImpFal

SEED = 20261222
EDGES = (0.0, -0.0, math.nan, 1e-12, -1e-12, 0.5, -0.5)


def _rng(name: str) -> random.Random:
    print(f"{name}: seed {SEED}")
    return random.Random(SEED)


def _vec(rng: random.Random, scale: float = 1.0, edges: bool = True) -> tuple[float, float, float]:
    def one() -> float:
        if edges and rng.random() < 0.15:
            return rng.choice(EDGES)
        return rng.uniform(-scale, scale)

    return (one(), one(), one())


def _same(a, b) -> bool:
    """Equal bit for bit: NaN equals NaN, 0.0 differs from -0.0."""
    if isinstance(a, tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return math.copysign(1.0, a) == math.copysign(1.0, b) and (a == b or (math.isnan(a) and math.isnan(b)))


def test_same_is_bit_for_bit():
    assert _same((0.0, math.nan), (0.0, math.nan))
    assert not _same(0.0, -0.0)
    assert not _same(1.0, math.nextafter(1.0, 2.0))


def _in_cells_composed(q, qd, prior_q, prior_qd, qcell, cell, k):
    if qcell is not None and prior_q is not None:
        qc = in_cell(prior_q, q, qcell)
        if k:
            prior_qd = innovate(prior_qd, prior_q, qc, k)
        q = qc
    if cell is not None:
        qd = in_cell(prior_qd, qd, cell)
    return q, qd


def test_in_cells_is_in_cell_and_innovate():
    rng = _rng("in_cells")
    for n in range(5000):
        q, qd, pq, pqd = (_vec(rng, 0.01) for _ in range(4))
        if n % 7 == 0:  # a prior exactly on a bound
            pq = (q[0] + 1e-3, q[1] - 1e-3, q[2])
        qcell = None if n % 5 == 0 else (1e-3, 1e-3, 0.0)
        cell = None if n % 6 == 0 else (2e-3, 0.0, 1e-3)
        prior_q = None if n % 11 == 0 else pq
        k = 0.0 if n % 3 == 0 else 250.0
        want = _in_cells_composed(q, qd, prior_q, pqd, qcell, cell, k)
        assert _same(in_cells(q, qd, prior_q, pqd, qcell, cell, k), want), (q, qd, pq, pqd, qcell, cell, k)


def test_predict_is_solve_mass_of_the_torque_balance(paper_arm):
    rng = _rng("predict")
    k = consts(paper_arm)
    for _ in range(2000):
        q, qd, u, d = _vec(rng, 2.0, False), _vec(rng, 2.0), _vec(rng, 20.0), _vec(rng, 5.0)
        t = terms(k, q[1], q[2])
        cqd = coriolis_times(t, qd, qd)
        a = solve_mass(t, (u[0] + d[0] - cqd[0], u[1] + d[1] - cqd[1] - t.G2, u[2] + d[2] - cqd[2] - t.G3))
        h = 0.5 * 1e-3 * 1e-3
        want = (
            tuple(q[i] + 1e-3 * qd[i] + h * a[i] for i in range(3)),
            tuple(qd[i] + 1e-3 * a[i] for i in range(3)),
        )
        assert _same(predict(t, cqd, q, qd, u, d, 1e-3), want)


def test_predict_pair_is_predict_under_each_estimate(paper_arm):
    rng = _rng("predict_pair")
    k = consts(paper_arm)
    for _ in range(2000):
        q, qd, u, d, dp = (
            _vec(rng, 2.0, False),
            _vec(rng, 2.0),
            _vec(rng, 20.0),
            _vec(rng, 5.0),
            _vec(rng, 5.0),
        )
        t = terms(k, q[1], q[2])
        cqd = coriolis_times(t, qd, qd)
        want = (*predict(t, cqd, q, qd, u, d, 1e-3), *predict(t, cqd, q, qd, u, dp, 1e-3))
        assert _same(predict_pair(t, cqd, q, qd, u, d, dp, 1e-3), want)


def test_terms_cqd_is_terms_and_coriolis_times(paper_arm):
    rng = _rng("terms_cqd")
    k = consts(paper_arm)
    for _ in range(2000):
        q, qd = _vec(rng, 3.0, False), _vec(rng, 5.0)
        t = terms(k, q[1], q[2])
        got_t, got_c = terms_cqd(k, q[1], q[2], qd)
        assert type(got_t) is Terms and _same(tuple(got_t), tuple(t))
        assert _same(got_c, coriolis_times(t, qd, qd)), (q, qd)


def test_terms_is_a_terms_with_the_named_fields(paper_arm):
    t = terms(consts(paper_arm), 0.3, -0.4)
    assert type(t) is Terms and len(t) == 9
    assert t.m11 == t[0] and t[8] == t.G3 and t._asdict()["hb"] == t[6]


def test_momentum_update_is_mass_times_and_ctqd_minus_g(paper_arm):
    rng = _rng("momentum")
    k = consts(paper_arm)
    for second in (True, False):
        fast = MomentumObserver((150.0, 80.0, 40.0), 1e-3, second)
        mom_prev = h_prev = None
        d1 = d2 = (0.0, 0.0, 0.0)
        for n in range(500):
            q, qd, tau = _vec(rng, 2.0, False), _vec(rng, 2.0, False), _vec(rng, 20.0, False)
            t = terms(k, q[1], q[2])
            cqd = coriolis_times(t, qd, qd)
            fast.update(t, cqd, qd, tau, 1e-3)
            mom, h = mass_times(t, qd), _ctqd_minus_g(t, cqd, qd)
            assert _same(fast.mom, mom) and _same(fast.h, h)
            if n:
                a = fast.a
                dbar = [(mom[i] - mom_prev[i]) / 1e-3 - tau[i] - 0.5 * (h[i] + h_prev[i]) for i in range(3)]
                d1 = tuple(d1[i] + a[i] * (dbar[i] - d1[i]) for i in range(3))
                d2 = tuple(d2[i] + a[i] * (d1[i] - d2[i]) for i in range(3)) if second else d1
            assert _same(fast.d1, d1) and _same(fast.d2, d2)
            mom_prev, h_prev = mom, h


def _gftsmc_law_composed(c, t, state, ref, dhat):
    q, qd = state
    g, i = c.cfg.gftsm, c.cfg.impfal
    r = c.cfg.reaching
    f = ImpFal(i.b, i.c, i.d, i.f1, i.f2)
    s, qd_r, qdd_r, sw = [], [], [], []
    for j in range(3):
        sj, a, b = gftsm(
            q[j] - ref.q[j], qd[j] - ref.qd[j], ref.qd[j], ref.qdd[j], g.alpha[j], g.beta[j], g.o / g.p, g.eps
        )
        s.append(sj)
        qd_r.append(a)
        qdd_r.append(b)
        sw.append(hybrid(sj, f(sj), r.mu1, r.mu2, r.k1[j], r.k2[j], r.z))
    m = mass_times(t, tuple(qdd_r))
    cc = coriolis_times(t, qd, tuple(qd_r))
    gg = (0.0, t.G2, t.G3)
    return tuple(m[j] + cc[j] + gg[j] - (q[j] - ref.q[j]) - dhat[j] + sw[j] for j in range(3)), tuple(s)


@pytest.mark.parametrize("name", ["ndo-bgftsmc", "bgftsmc"])
def test_gftsmc_law_is_gftsm_impfal_hybrid_and_the_model(paper_cfg, paper_arm, name):
    rng = _rng(name)
    c = make_controller(paper_cfg, paper_arm, name)
    gg = c.cfg.gftsm
    lo = 0.0 if gg.eps == 0.0 else gg.eps
    for n in range(3000):
        q, qd = _vec(rng, 1.5, False), _vec(rng, 2.0, False)
        scale = (1e-6, 1e-3, 0.1, 1.0)[n % 4]  # every zone of Imp-fal, the eps floor
        e, ed = _vec(rng, scale), _vec(rng, 10 * scale)
        if n % 13 == 0:
            e = (0.0, lo, -lo)  # on the floor, and e = 0
        ref = RefSample(
            tuple(q[j] - e[j] for j in range(3)),
            tuple(qd[j] - ed[j] for j in range(3)),
            _vec(rng, 3.0, False),
        )
        ref = RefSample(*(tuple(x if not math.isnan(x) else 0.0 for x in v) for v in ref))
        t = terms(c.k, q[1], q[2])
        dhat = _vec(rng, 5.0, False)
        got = c.law(ArmState(q, qd), ref, dhat)
        want, s = _gftsmc_law_composed(c, t, ArmState(q, qd), ref, dhat if c.observer else (0.0, 0.0, 0.0))
        assert _same(got, want), (q, qd, ref, dhat)
        assert _same(c.last_s, s)


def test_saturate_is_min_max(paper_cfg, paper_arm):
    rng = _rng("saturate")
    for lim in ((10.0, 20.0, 5.0), (math.inf, 1.0, math.inf)):
        c = make_controller(paper_cfg, paper_arm)
        c.tau_limit = lim
        for _ in range(2000):
            tau = _vec(rng, 40.0)
            want = tuple(min(max(tau[j], -lim[j]), lim[j]) for j in range(3))
            assert _same(c.saturate(tau), want)
