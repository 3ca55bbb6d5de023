"""Time integration of ``dp/dt = v(t, p)`` (§4.4): one stepping interface, the error control once.

Every method but ``ab2`` is an explicit Runge–Kutta tableau; :func:`advance` runs all of them:

- ``euler`` (order 1), ``heun`` and ``ralston`` (order 2) take fixed steps: ``dt``, shortened to
  ``cfl`` times the stability limit the force kernels estimate (``2 / max lam_i``), then split
  evenly over the interval. Ralston's method (Ralston 1962, "Runge-Kutta methods with minimum error
  bounds") is the two-stage second-order method with the smallest bound on its local error: its
  second stage at ``2/3 h``, weights ``1/4, 3/4``; it has Heun's stability polynomial ``1 + z +
  z^2 / 2`` (every two-stage second-order method has), so the same stable step, and the same two
  evaluations a step;
- ``ab2``, the two-step Adams–Bashforth method (order 2, fixed steps): ``y_{n+1} = y_n + h ((1 + w/2)
  k_n - (w/2) k_{n-1})`` with ``w = h_n / h_{n-1}`` (the variable-step form, Hairer, Norsett and
  Wanner I, III.5), ``k_n`` the velocities at the step's start and ``k_{n-1}`` the last step's. One
  evaluation a step, as Euler's, for second order: a massless foam's every evaluation is a velocity
  solve, so the method that reuses the last one is the cheap way to second order
  (docs/performance.md: at the accuracy of 2b's reference 13 evaluations where Ralston takes 16).
  A step without a last evaluation (the first, and after new parameters) is Ralston's, so that
  the start is second order too (an Euler start had 1.1 x the error over 0.2 s of bench sim's
  fresh packing; docs/performance.md); rupture, sources and reordering carry the last evaluation
  over (foamlab/sim/simulator.py). Its stable interval on the negative real axis is
  ``h lam <= 1``, half Euler's, so its steps are capped at ``cfl`` times half the stability limit;
- ``rk23`` (Bogacki–Shampine 3(2)) and ``rk45`` (Dormand–Prince 5(4)) are embedded pairs with error
  control: a step is accepted when ``max_i |err_i| / (tol r_i) <= 1``.

Whatever the method, no step moves a bubble further than ``max_move`` of its radius (the step is
shortened before it is taken, from the first stage, and rejected and retried shorter if a later stage
moved further), and a step that yields a non-finite value is rejected and retried at a quarter of its
length; when that cannot succeed, :class:`foamlab.SimulationError` is raised and the caller keeps its
last good state.

Why not scipy.integrate's steppers: they cannot cap the displacement per bubble, reject a step on
non-finite values and retry, or let rupture and sources change the number of unknowns between steps,
and their error norm is not relative to each bubble's radius.
"""

from __future__ import annotations

import functools
import inspect
import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from ..errors import SimulationError
from ._jit import kernel


@dataclass(frozen=True)
class Tableau:
    name: str
    order: int
    c: tuple
    a: tuple
    b: tuple
    b_err: tuple | None = None  # b - b_hat: the embedded error estimate
    fsal: bool = False


EULER = Tableau("euler", 1, (0.0,), ((),), (1.0,))
HEUN = Tableau("heun", 2, (0.0, 1.0), ((), (1.0,)), (0.5, 0.5))
RALSTON = Tableau("ralston", 2, (0.0, 2 / 3), ((), (2 / 3,)), (0.25, 0.75))
RK23 = Tableau(
    "rk23", 3, (0.0, 0.5, 0.75, 1.0),
    ((), (0.5,), (0.0, 0.75), (2 / 9, 1 / 3, 4 / 9)),
    (2 / 9, 1 / 3, 4 / 9, 0.0),
    (2 / 9 - 7 / 24, 1 / 3 - 1 / 4, 4 / 9 - 1 / 3, -1 / 8), fsal=True)
RK45 = Tableau(
    "rk45", 5, (0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0),
    ((), (1 / 5,), (3 / 40, 9 / 40), (44 / 45, -56 / 15, 32 / 9),
     (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729),
     (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656),
     (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84)),
    (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0.0),
    (35 / 384 - 5179 / 57600, 0.0, 500 / 1113 - 7571 / 16695, 125 / 192 - 393 / 640,
     -2187 / 6784 + 92097 / 339200, 11 / 84 - 187 / 2100, -1 / 40), fsal=True)

TABLEAUS = {t.name: t for t in (EULER, HEUN, RALSTON, RK23, RK45)}
ADAPTIVE = ("rk23", "rk45")
MULTISTEP = ("ab2",)
INTEGRATORS = ("euler", "heun", "ralston", "ab2", "rk23", "rk45")
ORDER = {**{name: tab.order for name, tab in TABLEAUS.items()}, "ab2": 2}
# each fixed-step method's stable step on the negative real axis, over Euler's (2 / lam)
STABLE_FRACTION = {"euler": 1.0, "heun": 1.0, "ralston": 1.0, "ab2": 0.5}


@dataclass
class StepControl:
    integrator: str
    dt: float          # fixed step (euler, heun, ralston, ab2) or first trial step (rk23, rk45)
    tol: float         # error tolerance as a fraction of each radius (rk23, rk45)
    max_move: float    # largest move in one step, as a fraction of the bubble's radius
    cfl: float         # fixed steps: at most cfl * the estimated stability limit (0: off)
    max_rejects: int = 60


@kernel
def _combine(out, y, h, c, ks, vout):
    """``out = y + h sum_j c[j] ks[j]`` over the stages ``ks`` (a tuple of the stage velocities,
    flattened: one loop over the numbers, 0.6 x the time of a loop over bubbles and axes), and,
    unless ``vout`` is empty, ``vout = sum_j c[j] ks[j]`` (the step's mean velocity, when ``c``
    are its weights ``b``)."""
    yf, of = y.reshape(-1), out.reshape(-1)
    m = len(ks)
    want_v = len(vout) > 0
    if m == 1:  # explicit Euler and every first stage: one fused multiply-add, vectorised
        hc0 = h * c[0]
        k0 = ks[0]
        for i in nb.prange(len(yf)):
            of[i] = yf[i] + hc0 * k0[i]
        return
    for i in nb.prange(len(yf)):
        v = 0.0
        for j in range(m):
            v += c[j] * ks[j][i]
        of[i] = yf[i] + h * v
        if want_v:
            vout[i] = v


_NO_V = np.zeros(0)
_ONE = np.ones(1)  # the weights b of a one-stage method (consistency: they sum to 1)


@kernel
def _ratio_kernel(v, r):
    """(max_i |v_i| / r_i, all finite)."""
    m = 0.0
    bad = 0
    for i in nb.prange(len(r)):
        q = (v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1] + v[i, 2] * v[i, 2]) / (r[i] * r[i])
        if not np.isfinite(q):
            bad += 1
        else:
            m = max(m, q)
    return np.sqrt(m), bad == 0


def _ratio(v, r):
    """max_i |v_i| / r_i (inf when any value is not finite)."""
    if len(r) == 0:
        return 0.0
    m, finite = _ratio_kernel(v, r)
    return float(m) if finite else np.inf


@kernel(allocates=True)
def step_velocity(y_new, y, h):
    """``(y_new - y) / h``: the mean velocity over an accepted step."""
    v = np.empty_like(y_new)
    inv = 1.0 / h
    for i in nb.prange(len(y_new)):
        for a in range(3):
            v[i, a] = (y_new[i, a] - y[i, a]) * inv
    return v


def rk_step(f, t, y, h, k1, tab: Tableau, rows=None):
    """One step of tableau ``tab``: (y_new, error estimate or None, last stage or None, the step's
    mean velocity ``sum_j b_j k_j``). ``rows``: bubbles whose velocity in every stage is the one
    ``k1`` gives them (subcycled ones). The stages are the arrays ``f`` returns, not copies."""
    s = len(tab.c)
    flat = [k1.reshape(-1)]
    if s == 1:  # explicit Euler: the one stage is the mean velocity, nothing to store
        y_new = np.empty_like(y)
        _combine(y_new, y, h, _ONE, (flat[0],), _NO_V)
        return y_new, None, None, k1
    ys = np.empty_like(y)
    stages = [k1]
    for st in range(1, s):
        _combine(ys, y, h, np.asarray(tab.a[st], float), tuple(flat), _NO_V)
        k = f(t + tab.c[st] * h, ys)
        if rows is not None:
            k = k.copy()  # the system may keep what it returned (a solver's next start)
            k[rows] = k1[rows]
        stages.append(k)
        flat.append(k.reshape(-1))
    y_new = np.empty_like(y)
    v_mean = np.empty_like(y)
    _combine(y_new, y, h, np.asarray(tab.b, float), tuple(flat), v_mean.reshape(-1))
    err = None
    if tab.b_err is not None:
        err = np.empty_like(y)
        _combine(err, np.zeros_like(y), h, np.asarray(tab.b_err, float), tuple(flat), _NO_V)
    return y_new, err, (stages[-1] if tab.fsal else None), v_mean


def ab2_step(y, h, k, k_last, h_last, rows=None, rows_last=None):
    """One variable-step Adams–Bashforth 2 step: ``(y_new, v)`` with ``v = (1 + w/2) k - (w/2)
    k_last``, ``w = h / h_last``, and ``y_new = y + h v``. ``rows``: bubbles that keep the velocity
    ``k`` gives them (subcycled ones: ``k`` holds their mean velocity over the step);
    ``rows_last``: those subcycled in the last step, which step with ``k`` too (Euler's step): their
    last evaluation belongs to a motion too stiff for the whole step, and extrapolating from it
    would throw them back and forth."""
    w = h / h_last
    y_new = np.empty_like(y)
    v = np.empty_like(y)
    _combine(y_new, y, h, np.array([1.0 + 0.5 * w, -0.5 * w]), (k.reshape(-1), k_last.reshape(-1)),
             v.reshape(-1))
    for take in (rows, rows_last):  # a few rows: put right after the pass, not copied before it
        if take is not None and len(take):
            v[take] = k[take]
            y_new[take] = y[take] + h * k[take]
    return y_new, v


@kernel
def _moved_kernel(y_new, y, r):
    m = 0.0
    bad = 0
    for i in nb.prange(len(r)):
        dx = y_new[i, 0] - y[i, 0]
        dy = y_new[i, 1] - y[i, 1]
        dz = y_new[i, 2] - y[i, 2]
        q = (dx * dx + dy * dy + dz * dz) / (r[i] * r[i])
        if not np.isfinite(q):
            bad += 1
        else:
            m = max(m, q)
    return np.sqrt(m), bad == 0


def _moved(y_new, y, r):
    """max_i |y_new_i - y_i| / r_i (inf when any value is not finite)."""
    if len(r) == 0:
        return 0.0
    m, finite = _moved_kernel(y_new, y, r)
    return float(m) if finite else np.inf


@functools.lru_cache(maxsize=None)
def _parameter_count(fn) -> int:
    """``fn``'s parameters, once a function: ``inspect.signature`` costs about 35 us, a few per cent
    of a draft step at N = 10,000 where every call advances one step."""
    return len(inspect.signature(fn).parameters)


def _takes_mean(accept) -> bool:
    """Whether ``accept`` takes the step's mean velocity as a fourth argument."""
    try:
        fn = getattr(accept, "__func__", None)
        if fn is not None:  # a bound method: its function's parameters but self
            return _parameter_count(fn) - 1 >= 4
        return len(inspect.signature(accept).parameters) >= 4
    except (TypeError, ValueError):
        return False


def advance(system, duration: float, ctl: StepControl, stats: dict):
    """Advance ``system`` by exactly ``duration`` seconds.

    ``system`` provides ``t``, ``y`` (positions), ``radii``, ``rhs(t, y) -> v``, ``stable_dt``
    (from the last ``rhs``), ``accept(t, y, h)`` (commits a step, runs events) and ``version``
    (changes when events or parameters change the unknowns; a cached stage is then dropped).
    Optionally, for fixed steps, ``step_limits()`` (right after a first stage; it may tighten
    ``stable_dt`` and returns ``(rows, mu)`` of bubbles that may step on their own, or None) and
    ``subcycle(t, y, h, rows, k)`` (their mean velocities over the step into ``k[rows]``): a bubble
    of those whose ``mu h`` exceeds the stable ``2 cfl`` is subcycled, and ``stable_dt`` leaves
    them out (foamlab/sim/subcycle.py). Optionally ``max_rate``: ``max_i |v_i| / r_i`` of the
    last ``rhs`` (``inf`` when a value is not finite), which saves a pass over the velocities.
    An ``accept`` that takes a fourth argument is given the step's mean velocity
    (``sum_j b_j k_j``, which ``(y_new - y) / h`` equals but for rounding). ``ab2`` keeps each
    step's first evaluation in ``system.ab_last`` (``(k, h, version, subcycled rows)``, set before
    ``accept``, which may reorder ``k`` with the unknowns and stamp the new version; a later
    version drops it) from one step and one call to the next. Optionally ``note_move(m)``, called
    right before each ``accept`` with ``m = max_i |y_new_i - y_i| / r_i`` of that step (the move
    the step's limit measured; a neighbour list can sum them instead of measuring again)."""
    multistep = ctl.integrator in MULTISTEP
    tab = EULER if multistep else TABLEAUS[ctl.integrator]
    adaptive = ctl.integrator in ADAPTIVE
    stable = STABLE_FRACTION.get(ctl.integrator, 1.0)
    t_end = system.t + duration
    eps = 1e-12 * max(1.0, abs(t_end))
    h_next = getattr(system, "h_next", None) or ctl.dt
    k1, k1_version, vr = None, None, None
    step_limits = getattr(system, "step_limits", None) if not adaptive and ctl.cfl > 0 else None
    takes_mean = _takes_mean(system.accept)
    note_move = getattr(system, "note_move", None)
    lone = None
    rejects = 0
    while t_end - system.t > eps:
        t, y, r = system.t, system.y, system.radii
        if k1 is None or k1_version != system.version:
            k1 = system.rhs(t, y)
            k1_version = system.version
            lone = step_limits() if step_limits is not None else None
            vr = getattr(system, "max_rate", None)  # max |v_i| / r_i, where rhs worked it out
            vr = _ratio(k1, r) if vr is None else float(vr)
            if vr == np.inf:
                raise SimulationError(
                    f"non-finite velocities at t = {t:.6g} s from a finite state; parameters "
                    "or positions are outside what the model can handle")
        elif vr is None:
            vr = _ratio(k1, r)
        remaining = t_end - t
        if adaptive:
            h = min(h_next, remaining)
        else:
            h_fix = ctl.dt
            if ctl.cfl > 0 and system.stable_dt < math.inf:
                h_fix = min(h_fix, ctl.cfl * stable * system.stable_dt)
            h = remaining / math.ceil(remaining / h_fix - 1e-9) if h_fix < remaining else remaining
            if rejects:
                h = min(h, h_next)
        kh, vh, rows = k1, vr, None
        for _cap in range(4):
            if lone is not None:  # lone bubbles the step is too long for take substeps
                rows = lone[0][lone[1] * h > 2.0 * stable * ctl.cfl]
                if len(rows):
                    kh = k1.copy()
                    system.subcycle(t, y, h, rows, kh)
                    vh = _ratio(kh, r)
                else:
                    kh, vh, rows = k1, vr, None
            if h * vh <= ctl.max_move:
                break
            h = 0.9 * ctl.max_move / vh  # 0.9: later stages may move a little further
            stats["capped_steps"] += 1
        last = getattr(system, "ab_last", None) if multistep else None
        if last is not None and last[2] == system.version and len(last[0]) == len(k1):
            y_new, v_mean = ab2_step(y, h, kh, last[0], last[1], rows, last[3])
            k_last, err = None, None
            moved = _moved(y_new, y, r)
        else:  # ab2 without a last evaluation starts with Ralston's step: second order throughout
            step_tab = RALSTON if multistep else tab
            y_new, err, k_last, v_mean = rk_step(system.rhs, t, y, h, kh, step_tab, rows)
            # one stage: the move is h |k1| (k1 was checked finite); else measure it
            moved = h * vh if len(step_tab.c) == 1 else _moved(y_new, y, r)
        reason = None
        if moved == np.inf or (err is not None and _ratio(err, r) == np.inf):
            reason, shrink = "non-finite", 0.25
        else:
            if moved > ctl.max_move * 1.000001:
                reason, shrink = "max_move", 0.9 * ctl.max_move / moved
            elif adaptive:
                en = _ratio(err, r) / ctl.tol
                if en > 1.0:
                    reason, shrink = "error", max(0.2, 0.9 * en ** (-1.0 / tab.order))
                else:
                    grow = 0.9 * en ** (-1.0 / tab.order) if en > 0 else 5.0
                    # right after a rejection, do not grow again (Hairer, Norsett, Wanner II.4)
                    h_next = h * min(1.0 if rejects else 5.0, grow)
        if reason is not None:
            stats["rejected_steps"] += 1
            by = stats.setdefault("rejected_by", {})
            by[reason] = by.get(reason, 0) + 1
            rejects += 1
            h_next = h * shrink
            if rejects > ctl.max_rejects or h_next < 1e-14 * max(1.0, abs(t)):
                raise SimulationError(
                    f"step rejected {rejects} times at t = {t:.6g} s (last reason: {reason}, "
                    f"step {h:.3g} s); the last good state is kept")
            continue
        rejects = 0
        if not adaptive:
            h_next = ctl.dt
        stats["steps"] += 1
        if multistep:  # this step's first evaluation for the next step; accept keeps it valid
            system.ab_last = (k1, h, system.version, rows)  # (or changes the version: dropped)
        version = system.version
        if note_move is not None:
            note_move(moved)
        if takes_mean:
            system.accept(t + h, y_new, h, v_mean)
        else:
            system.accept(t + h, y_new, h)
        if k_last is not None and system.version == version:
            k1, vr = k_last, None  # FSAL: the last stage is the next step's first
        else:
            k1 = None
    system.t = t_end if abs(system.t - t_end) <= eps else system.t
    system.h_next = h_next
