"""The stepping rules every integrator shares: exact intervals, step caps, rejection of non-finite
steps, and a clear error that keeps the last good state."""

import numpy as np
import pytest

from foamlab import FoamState, SimulationError, Simulator
from foamlab.sim.integrators import RK23, RK45, TABLEAUS, StepControl, advance, rk_step

from .helpers import random_foam, scene


@pytest.mark.parametrize("tab", [RK23, RK45])
def test_embedded_pairs_are_consistent(tab):
    """Row sums of a equal c; b and b_hat each sum to 1 (so b_err sums to 0)."""
    for s in range(1, len(tab.c)):
        assert sum(tab.a[s]) == pytest.approx(tab.c[s])
    assert sum(tab.b) == pytest.approx(1.0)
    assert sum(tab.b_err) == pytest.approx(0.0, abs=1e-15)


@pytest.mark.parametrize("name", ["euler", "heun", "ralston", "ab2"])
def test_fixed_step_order_on_a_smooth_problem(name):
    """A bubble held against a plane by attraction, never leaving contact, relaxes linearly:
    s' = (k_r (1 - s) - k_a (2 s - 1)) / k_air (r = 1). Fixed steps converge at the textbook order."""
    errs = []
    for dt in (0.02, 0.01):
        sc = scene({"k_r": 1.0, "k_a": 0.5, "k_air": 1.0},
                   [{"kind": "plane", "normal": [0, 0, 1], "k_of": 0.0}],
                   accuracy={"level": "balanced", "integrator": name, "dt": dt, "cfl": 0.0,
                             "max_move": 1.0})
        sim = Simulator(sc, state=FoamState(np.array([[0.0, 0.0, 0.9]]), np.array([1.0])))
        sim.advance(0.4)
        lam, s_eq = 2.0, 0.75
        errs.append(abs(sim.state.positions[0, 2] - (s_eq + (0.9 - s_eq) * np.exp(-lam * 0.4))))
    assert np.log2(errs[0] / errs[1]) == pytest.approx({"euler": 1, "heun": 2, "ralston": 2, "ab2": 2}[name],
                                                       abs=0.2)


def test_ralston_is_its_own_second_order_method():
    """Ralston's tableau (Ralston 1962): consistent (sum b = 1, sum b c = 1/2, c_2 = a_21 = 2/3),
    second order on a non-autonomous problem y' = t y (y = exp(t^2 / 2)), and not Heun there (on
    an autonomous linear system every two-stage second-order method gives the same step). Its
    smaller error bound is over all problems, not on each: here Heun's error is the smaller."""
    from foamlab.sim.integrators import HEUN, RALSTON

    assert RALSTON.c == (0.0, 2 / 3) and RALSTON.a[1] == (2 / 3,)
    assert sum(RALSTON.b) == pytest.approx(1.0)
    assert sum(b * c for b, c in zip(RALSTON.b, RALSTON.c)) == pytest.approx(0.5)
    f = lambda t, y: t * y
    errs = {}
    for tab in (HEUN, RALSTON):
        errs[tab.name] = []
        for n in (20, 40):
            y, h = np.array([[1.0]]), 1.0 / n
            for k in range(n):
                y, _, _, _ = rk_step(f, k * h, y, h, f(k * h, y), tab)
            errs[tab.name].append(abs(y[0, 0] - np.exp(0.5)))
        assert np.log2(errs[tab.name][0] / errs[tab.name][1]) == pytest.approx(2.0, abs=0.2)
    assert abs(errs["ralston"][0] - errs["heun"][0]) > 0.5 * errs["heun"][0]


@pytest.mark.parametrize("name", sorted(TABLEAUS))
def test_tableau_order_on_a_linear_system(name):
    """y' = A y with a rotating, decaying A: each tableau's global error falls at its order."""
    tab = TABLEAUS[name]
    A = np.array([[-0.5, 2.0, 0.0], [-2.0, -0.5, 0.0], [0.0, 0.0, -1.0]])
    w, V = np.linalg.eig(A)
    y0 = np.array([[1.0, 0.5, -0.3]])
    exact = (V @ np.diag(np.exp(w)) @ np.linalg.inv(V)).real @ y0[0]
    f = lambda t, y: y @ A.T
    errs = []
    for n in (20, 40):
        y, h = y0.copy(), 1.0 / n
        for _ in range(n):
            y, err, _, _ = rk_step(f, 0.0, y, h, f(0.0, y), tab)
        errs.append(np.abs(y[0] - exact).max())
    assert np.log2(errs[0] / errs[1]) == pytest.approx(tab.order, abs=0.3)


class Linear:
    """``y' = A y (+ t c)`` as the system :func:`advance` steps (no stability limit); ``version``
    can be bumped by a test, as events do."""

    def __init__(self, A, y0, c=None):
        self.A, self.c = A, c
        self.t, self.y, self.radii = 0.0, y0.copy(), np.ones(len(y0))
        self.stable_dt, self.version, self.calls = np.inf, 0, 0

    def rhs(self, t, y):
        self.calls += 1
        return y @ self.A.T + (0.0 if self.c is None else t * self.c)

    def accept(self, t, y, h):
        self.t, self.y = t, y


def _ab2_plain(f, y, t, steps):
    """The textbook variable-step Adams-Bashforth 2 (Hairer, Norsett, Wanner I, III.5), started by
    Ralston's step (second stage at 2/3 h, weights 1/4, 3/4): ``y += h ((1 + w/2) f_n - (w/2)
    f_{n-1})``, ``w = h_n / h_{n-1}``."""
    k_last, h_last = None, None
    for h in steps:
        k = f(t, y)
        if k_last is None:
            y = y + h * (0.25 * k + 0.75 * f(t + 2 * h / 3, y + 2 * h / 3 * k))
        else:
            w = h / h_last
            y = y + h * ((1 + w / 2) * k - (w / 2) * k_last)
        k_last, h_last, t = k, h, t + h
    return y


A_ROT = np.array([[-0.5, 2.0, 0.0], [-2.0, -0.5, 0.0], [0.0, 0.0, -1.0]])


def test_ab2_is_the_variable_step_adams_bashforth_method():
    """Two calls of advance (steps of 0.35 / 4 then 0.65 / 7: uneven), one evaluation a step,
    against the plain method written out; the history carries over from one call to the next."""
    y0 = np.array([[1.0, 0.5, -0.3], [0.2, -1.0, 0.4]])
    c = np.array([0.1, 0.0, -0.2])
    sys_ = Linear(A_ROT, y0, c)
    ctl = StepControl("ab2", 0.1, 0.0, 10.0, 0.0)
    stats = {"steps": 0, "rejected_steps": 0, "capped_steps": 0}
    advance(sys_, 0.35, ctl, stats)
    advance(sys_, 0.65, ctl, stats)
    assert stats["steps"] == 11 and sys_.calls == 12  # the starting step takes two
    want = _ab2_plain(lambda t, y: y @ A_ROT.T + t * c, y0, 0.0, [0.35 / 4] * 4 + [0.65 / 7] * 7)
    np.testing.assert_allclose(sys_.y, want, rtol=1e-13, atol=1e-15)
    # not Ralston's method throughout (a method without history)
    from foamlab.sim.integrators import RALSTON
    f = lambda t, y: y @ A_ROT.T + t * c
    y, t = y0.copy(), 0.0
    for h in [0.35 / 4] * 4 + [0.65 / 7] * 7:
        y, _, _, _ = rk_step(f, t, y, h, f(t, y), RALSTON)
        t += h
    assert np.abs(sys_.y - y).max() > 1e-4


def test_ab2_starts_again_when_the_unknowns_change():
    """A changed ``version`` that the system did not carry the history over (new parameters)
    drops the last evaluation: the next step is the starting one, then Adams-Bashforth again."""
    y0 = np.array([[1.0, 0.5, -0.3]])
    sys_ = Linear(A_ROT, y0)
    ctl = StepControl("ab2", 0.1, 0.0, 10.0, 0.0)
    stats = {"steps": 0, "rejected_steps": 0, "capped_steps": 0}
    advance(sys_, 0.3, ctl, stats)
    sys_.version += 1
    advance(sys_, 0.3, ctl, stats)
    f = lambda t, y: y @ A_ROT.T
    want = _ab2_plain(f, _ab2_plain(f, y0, 0.0, [0.1] * 3), 0.3, [0.1] * 3)
    np.testing.assert_allclose(sys_.y, want, rtol=1e-13)
    kept = _ab2_plain(f, y0, 0.0, [0.1] * 6)
    assert np.abs(sys_.y - kept).max() > 1e-4


def test_ab2_global_error_is_second_order():
    """On the linear system of the tableau test: halving the step quarters the error."""
    y0 = np.array([[1.0, 0.5, -0.3]])
    w, V = np.linalg.eig(A_ROT)
    exact = (V @ np.diag(np.exp(w)) @ np.linalg.inv(V)).real @ y0[0]
    errs = []
    for dt in (0.05, 0.025):
        sys_ = Linear(A_ROT, y0)
        advance(sys_, 1.0, StepControl("ab2", dt, 0.0, 10.0, 0.0),
                {"steps": 0, "rejected_steps": 0, "capped_steps": 0})
        errs.append(np.abs(sys_.y[0] - exact).max())
    assert np.log2(errs[0] / errs[1]) == pytest.approx(2.0, abs=0.2)


def test_ab2_takes_half_the_stable_step():
    """Its stable interval is h lam <= 1 where Euler's is 2: with a stability limit the steps are
    cfl times half of it."""
    class Stiff(Linear):
        def rhs(self, t, y):
            self.stable_dt = 2.0 / 40.0  # lam = 40
            return super().rhs(t, y)

    A = -40.0 * np.eye(3)
    for name, expect in (("euler", 13), ("ab2", 25)):  # 0.5 s in steps of 0.8 x 0.05, 0.8 x 0.025
        sys_ = Stiff(A, np.ones((1, 3)))
        stats = {"steps": 0, "rejected_steps": 0, "capped_steps": 0}
        advance(sys_, 0.5, StepControl(name, 1.0, 0.0, 10.0, 0.8), stats)
        assert stats["steps"] == expect, name
        assert np.all(np.abs(sys_.y) < 1.0)  # decayed, not blown up


class Faulty(Simulator):
    """Returns NaN from every stage after the third accepted step."""

    def rhs(self, t, y):
        v = super().rhs(t, y)
        if self.stats["steps"] >= 3 and t > self.t:
            return np.full_like(v, np.nan)
        return v


def test_non_finite_steps_are_rejected_then_reported_and_the_state_kept():
    sim = Faulty(scene({"k_v": 1.0}, accuracy={"level": "balanced", "integrator": "heun", "dt": 0.02}),
                 state=random_foam(50, seed=1))
    sim.advance(0.02 * 3)
    good = sim.state
    with pytest.raises(SimulationError, match="rejected"):
        sim.advance(1.0)
    assert sim.stats["rejected_steps"] > 10
    assert sim.stats["rejected_by"] == {"non-finite": sim.stats["rejected_steps"]}
    np.testing.assert_array_equal(sim.state.positions, good.positions)
    assert sim.time == good.time


def test_no_step_moves_a_bubble_further_than_the_cap():
    """A bubble deep inside an obstacle is pushed out hard; every step stays within max_move r."""
    sc = scene({"k_r": 50.0, "k_air": 0.01}, [{"kind": "sphere", "center": [0, 0, 0], "radius": 3.0}],
               accuracy={"level": "balanced", "max_move": 0.1})
    st = FoamState(np.array([[0.5, 0.2, 0.1], [0.0, 1.0, -0.5]]), np.array([0.3, 0.6]))
    sim = Simulator(sc, state=st)
    moves = []
    orig = sim.accept

    def accept(t, y, h):
        moves.append(np.max(np.linalg.norm(y - sim._pos, axis=1) / sim._rad))
        orig(t, y, h)

    sim.accept = accept
    sim.advance(2.0)
    assert max(moves) <= 0.1 * (1 + 1e-6)
    assert np.all(np.linalg.norm(sim.state.positions, axis=1) > 3.0)  # pushed out of the obstacle


@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf"), "1", None])
def test_advance_rejects_bad_durations(bad):
    sim = Simulator(scene({}), state=random_foam(5))
    with pytest.raises(ValueError, match="seconds"):
        sim.advance(bad)


def test_accept_gets_the_mean_velocity_only_where_it_takes_four_arguments():
    """advance hands ``accept`` the step's mean velocity when its signature has room for it, for
    bound methods (whose parameter count is cached per function) and plain callables alike."""
    from foamlab.sim.integrators import _takes_mean

    class Three:
        def accept(self, t, y, h):
            pass

    class Four:
        def accept(self, t, y, h, v=None):
            pass

    for _ in range(2):  # the second time from the cache
        assert not _takes_mean(Three().accept)
        assert _takes_mean(Four().accept)
    assert not _takes_mean(lambda t, y, h: None)
    assert _takes_mean(lambda t, y, h, v: None)
    assert _takes_mean(print) in (True, False)  # a builtin: no error, whatever its signature says
    seen = []
    lin = Linear(np.zeros((3, 3)), np.ones((2, 3)))
    lin.accept = lambda t, y, h, v: seen.append(v is not None) or Linear.accept(lin, t, y, h)
    stats = {"steps": 0, "rejected_steps": 0, "capped_steps": 0}
    advance(lin, 0.05, StepControl("euler", 0.01, 0.0, 10.0, 0.0), stats)
    assert stats["steps"] == 5 and seen == [True] * 5
