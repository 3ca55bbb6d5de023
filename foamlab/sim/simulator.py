"""The simulator: assembles only the effects a scene calls for, and advances the foam (§4).

``Simulator(scene, seed=0, state=None)`` builds a pipeline from the scene: the attraction pass only
when ``k_a > 0``, the linear velocity solve only when ``k_v > 0``, the object pass only with objects,
events only with rupture or sources, gravity only when it is non-zero. ``set_params`` may change any
coefficient from another thread while ``advance`` runs; changes take effect at the next step, and
the pipeline is rebuilt when one crosses zero. ``stats`` says which effects are active and how long
each phase took.
"""

from __future__ import annotations

import math
import threading
import time

import msgspec
import numpy as np

from ..errors import PresetError
from ..scene import Scene
from ..state import FoamState
from . import accuracy as _accuracy
from . import events, forces, subcycle as _subcycle, velocity
from ._jit import runs
from .allocator import keep_freed_memory
from .integrators import ADAPTIVE, StepControl, advance, step_velocity
from .neighbours import NeighbourList, order_scatter, spatial_order
from ..geometry.periodic import NOT_PERIODIC, PeriodicBox
from ..geometry.surfaces import compile_surfaces

# Bubbles are kept in spatial order (cells of the neighbour grid) for memory locality: a foam in
# random order steps 1.25 x (10,000 bubbles), 1.5 x (30,000) to 1.75 x (100,000) slower. Below
# REORDER_MIN bubbles the arrays stay in cache and the order does not matter; the order is renewed
# every REORDER_EVERY neighbour rebuilds when it has become scattered. The public arrays (state,
# evaluate) keep the caller's order throughout.
REORDER_MIN = 5_000
REORDER_EVERY = 20
REORDER_GAIN = 2.0  # reorder when array neighbours lie this much further apart than they would
PHASES = ("neighbours", "forces", "objects", "velocity", "integrate", "events")
LIVE_PARAMS = ("k_r", "k_a", "k_v", "k_air", "gravity", "rupture_rate", "source_rate", "accuracy")


class Simulator:
    """Advances a :class:`FoamState` under the §4 model of a :class:`Scene`."""

    def __init__(self, scene: Scene, seed: int = 0, state: FoamState | None = None):
        if not isinstance(scene, Scene):
            raise TypeError(f"scene: expected a foamlab.Scene, got {type(scene).__name__}")
        if not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed: must be a non-negative integer, got {seed!r}")
        self.seed = int(seed)
        keep_freed_memory()  # a step's work arrays would otherwise fault their pages in anew
        self.rng = np.random.default_rng(self.seed)
        st = scene.initial_state() if state is None else state
        self._pos = st.positions.copy()
        self._rad = st.radii.copy()
        self._ids = st.ids.copy()
        self._vel = st.velocities.copy()
        self.t = float(st.time)
        self._next_id = int(self._ids.max()) + 1 if len(self._ids) else 0
        self._lock = threading.Lock()
        self._buffers: dict = {}
        self._obj_bound = 0.0  # the last evaluation's max lam^o_i / D_i (forces.object_forces)
        # the last velocity solve, the next one's start: at first the state's own velocities (a
        # state from a running foam carries the mean velocities of its last step, a close start for
        # the first solve; a fresh packing's are zero, the same start as none)
        self._v_last = self._vel.copy() if len(self._vel) == len(self._rad) else np.zeros((0, 3))
        self._evaluating = False  # evaluate() is running (its rhs reports every count)
        # internal order -> the caller's: bubble k of the arrays is number _rank[k] in the
        # caller's order (the initial state's, newborns appended); None while they agree
        self._rank = None
        self._reorder_at = 0  # the neighbour-rebuild count at which to renew the order
        self._pending: dict = {}
        self.version = 0
        self.h_next = None
        self.ab_last = None  # ab2's last evaluation (foamlab/sim/integrators.py advance)
        self._step_move = math.inf  # the integrator's largest move of the step being accepted
        self.stats = {"steps": 0, "rejected_steps": 0, "capped_steps": 0, "neighbour_rebuilds": 0,
                      "phase_seconds": {p: 0.0 for p in PHASES}, "solver_iterations": 0,
                      "residual": 0.0, "stable_dt": math.inf, "ruptured": 0, "born": 0,
                      "kept_inside": 0, "solver_iterations_total": 0, "rejected_by": {},
                      "reorders": 0, "evaluations": 0, "subcycled": 0, "substeps": 0}
        mean_r = float(self._rad.mean()) if len(self._rad) else _source_mean_radius(scene)
        self._length = mean_r
        self._configure(scene)
        self._publish()

    # ------------------------------------------------------------------------------ public
    @property
    def state(self) -> FoamState:
        """A copy of the current frame (safe to read from any thread), in the caller's order: the
        initial state's, with bubbles born since appended and ruptured ones left out."""
        pos, rad, vel, ids, t, rank = self._snapshot
        if self._box is not None:  # reported wrapped into the box (docs/model.md)
            pos, vel = self._box.wrap(pos, t, vel)
        return FoamState(_unsort(pos, rank), _unsort(rad, rank), _unsort(vel, rank),
                         _unsort(ids, rank), t)

    @property
    def time(self) -> float:
        return self._snapshot[4]

    @property
    def scene(self) -> Scene:
        """The scene with the current parameters, including changes not yet applied."""
        with self._lock:
            return self._pending_scene if self._pending else self._scene

    @property
    def effects(self) -> list[str]:
        return list(self._effects)

    def advance(self, seconds: float) -> FoamState:
        """Advance simulated time by exactly ``seconds`` (sub-steps as the accuracy needs)."""
        if isinstance(seconds, bool) or not isinstance(seconds, (int, float, np.floating)) \
                or not math.isfinite(seconds) or seconds < 0:
            raise ValueError(f"seconds: must be a finite number >= 0, got {seconds!r}")
        self._apply_pending()
        t0 = time.perf_counter()
        try:
            advance(self, float(seconds), self._control, self.stats)
        finally:
            self.stats["last_advance_seconds"] = time.perf_counter() - t0
            self._publish()
        return self.state

    def set_params(self, **changes) -> None:
        """Change live parameters (``k_r``, ``k_a``, ``k_v``, ``k_air``, ``gravity``,
        ``rupture_rate``, ``source_rate``, ``accuracy``); validated now, applied at the next step.
        Safe to call from another thread while :meth:`advance` runs."""
        unknown = sorted(set(changes) - set(LIVE_PARAMS))
        if unknown:
            raise PresetError(unknown[0], f"not a live parameter; allowed: {', '.join(LIVE_PARAMS)}")
        with self._lock:
            merged = {**self._pending, **changes}
            scene = _changed_scene(self._scene, merged)  # raises PresetError naming the field
            _accuracy.resolve(scene.accuracy)
            self._pending = merged
            self._pending_scene = scene

    def evaluate(self) -> dict:
        """The §4.4 quantities at the current positions: ``velocities``, ``b`` (= F^ra + g + F_g),
        ``drag`` (kof + k_air), ``n_nb`` (|NB_i|), ``n_obj`` (|NO_i|) and the solver ``residual``."""
        self._apply_pending()
        self._evaluating = True
        try:
            return self._evaluate()
        finally:
            self._evaluating = False

    def _evaluate(self) -> dict:
        if self._box is None:
            v = self.rhs(self.t, self._pos)
        else:
            # at the reported (wrapped) positions: under shear b's x depends on which image of a
            # bubble the arrays hold (docs/model.md); the list is rebuilt for the arrays' own after
            saved = self._v_last
            y, self._v_last = self._box.wrap(self._pos, self.t, saved if len(saved) else None)
            if self._v_last is None:
                self._v_last = saved
            self._nl.invalidate()
            v = self.rhs(self.t, y)
            self._v_last = saved
            self._nl.invalidate()
        b, D, n_nb, n_obj = self._last_eval
        k = self._rank
        return {"velocities": _unsort(v, k), "b": _unsort(b, k), "drag": _unsort(D, k),
                "n_nb": _unsort(n_nb, k), "n_obj": _unsort(n_obj, k),
                "residual": self.stats["residual"]}

    def potential_energy(self) -> float:
        """``U`` of docs/model.md: overlapping pairs plus touching object surfaces."""
        pos, rad = self._pos, self._rad
        e = 0.0
        if len(rad) > 1:
            self._nl.update(pos, rad, t=self.t)
            e += forces.pair_energy(pos, rad, self._nl.start, self._nl.index,
                                    self._scene.foam.k_r, self._nl.half, self._box_array(self.t))
        if self._surf.count:
            s = self._surf
            e += forces.object_energy(pos, rad, s.kind, s.at(self.t), s.coef)
        return float(e)

    def stress(self) -> dict:
        """The foam's elastic (contact) stress now, from the virial of the bubble-bubble forces
        (docs/model.md "Stress"): ``sigma = -(1/V) sum_pairs (p_i - p_j) (x) F_ij`` with ``V``
        the periodic box's volume (for a scene without a box: the volume of the bubbles' bounding
        box, a rough figure). Returns ``sigma`` (3, 3), ``pressure`` (``-tr(sigma)/3``),
        ``shear`` (``sigma_xy``), ``contacts`` (pairs in contact) and ``z`` (mean contacts a
        bubble, rattlers included)."""
        from . import stress as _stress

        return _stress.elastic_stress(self)

    # ------------------------------------------------------------------ pipeline assembly
    def _configure(self, scene: Scene) -> None:
        self._scene = scene
        f = scene.foam
        acc = _accuracy.resolve(scene.accuracy)
        self.accuracy = acc
        self._control = StepControl(acc.integrator, acc.dt, acc.tol, acc.max_move, acc.cfl)
        self._surf = compile_surfaces(scene.simulated_objects(), f.k_r, f.k_a)
        self._clear_of = None  # the surfaces may have changed: every clearance record is void
        self._gravity = np.array(f.gravity, float)
        self._box = PeriodicBox.of(scene)
        self._drag_filled = None  # k_air or the surfaces may have changed: D is filled again
        skin = acc.skin * self._length
        # without attraction and viscosity nothing needs the contact graph: each pair once will do
        half = f.k_a == 0 and f.k_v == 0
        if not hasattr(self, "_nl") or self._nl.skin != skin or self._nl.half != half \
                or self._nl.box != self._box:
            self._nl = NeighbourList(skin, half, box=self._box)
        eff = ["repulsion", "air"]
        if f.k_a > 0:
            eff.append("attraction")
        if f.k_v > 0:
            eff.append("viscosity")
        if self._surf.count:
            eff.append("objects")
            if np.any(self._surf.coef[:, 2] > 0):
                eff.append("friction")
        if np.any(self._gravity != 0):
            eff.append("gravity")
        if f.rupture_rate > 0:
            eff.append("rupture")
        if any(s.rate > 0 for s in f.sources):
            eff.append("sources")
        if self._box is not None:
            eff.append("periodic")
            if self._box.shear_rate != 0.0:
                eff.append("shear")
        self._effects = tuple(eff)
        # nothing after the half-list pass (no surfaces, no shear flow, no velocity system): the
        # pass works out the velocities too (forces.repulsion_owned)
        self._velocities_in_pass = half and not self._surf.count and "shear" not in eff
        # lone bubbles against objects step on their own (foamlab/sim/subcycle.py): fixed steps
        # only (an adaptive pair's error control already sizes its steps), not under shear (whose
        # flow term is not in the lone bubble's velocity)
        self.subcycling = bool(acc.subcycle and acc.integrator not in ADAPTIVE and acc.cfl > 0
                               and self._surf.count and "shear" not in eff)
        self.stats["effects"] = list(eff)
        self.stats["accuracy"] = acc.level
        self.version += 1

    def _apply_pending(self) -> None:
        with self._lock:
            if not self._pending:
                return
            scene = self._pending_scene
            self._pending = {}
        self._configure(scene)
        self.h_next = None

    # ------------------------------------------------ the system the integrator advances
    @property
    def y(self):
        return self._pos

    @property
    def radii(self):
        return self._rad

    def rhs(self, t: float, y: np.ndarray) -> np.ndarray:
        """``v(t, p)``: the massless velocities (§4.4) of positions ``y`` at time ``t``.

        Phases, each timed in ``stats["phase_seconds"]`` and each run only when its effect is on:
        neighbours (Verlet list, rebuilt when stale), forces (contacts, repulsion, gravity,
        attraction), objects (surface forces and friction), velocity (the §4.4 system)."""
        n = len(self._rad)
        F = self._buffer("F", (n, 3))   # becomes b_i = F^ra_i + g_i + F_g
        lam = self._buffer("lam", (n,))  # stiffness bound per bubble (stable step), written by the forces
        D = self._buffer("D", (n,))      # kof_i + k_air
        if self._surf.count or self._drag_filled is not D:  # without surfaces it stays k_air
            D[:] = self._scene.foam.k_air
            self._drag_filled = None if self._surf.count else D
        contacts, done = self._bubble_forces(t, y, F, lam, self._velocities_in_pass)
        if "shear" in self._effects and n:
            k_v = self._scene.foam.k_v if "viscosity" in self._effects else 0.0
            b = self._box
            forces.shear_flow(y, contacts[1], contacts[0], contacts[2], self._box_array(t),
                              b.shear_rate, 0.5 * (b.lo[1] + b.hi[1]), self._scene.foam.k_air, k_v, F)
        n_obj = self._object_forces(t, y, contacts[0], F, D, lam)
        v, bounds = self._solve_velocities(F, D, contacts, lam, n_obj, done)
        self._last_eval = (F, D, contacts[0], n_obj)
        self._last_contacts = contacts
        if bounds is None:  # a velocity system was solved (n > 1): the bounds take their own pass
            bounds = forces.stiffest(lam, D, contacts[0], self._scene.foam.k_v, n_obj, self.subcycling, v,
                                     self._rad)
        lmax, self.max_rate = bounds
        self.stable_dt = 2.0 / lmax if lmax > 0 else math.inf
        self.stats["stable_dt"] = self.stable_dt
        return v

    def step_limits(self):
        """Called by fixed-step integrators right after a step's first stage (the last
        :meth:`rhs` is at the step's start). Tightens ``stable_dt`` by the rigid modes of clusters
        against surfaces (forces.rigid_stiffest; with viscosity only: without it
        ``stable_dt`` already divides every stiffness by the bare drag) and returns the bubbles
        that step on their own when the step is too long for them, ``(rows, mu)``, or None when
        subcycling is off (foamlab/sim/subcycle.py)."""
        if not self._surf.count or not len(self._rad):
            return None
        _F, D, n_nb, n_obj = self._last_eval
        if "viscosity" in self._effects:
            # a cluster's rate is at most its stiffest touching member's lam^o_i / D_i (from
            # object_forces): the pass over the contacts is needed only where that could shorten
            # the step
            bound = self._obj_bound
            m = 0.0
            if bound > 0.0 and 2.0 / bound < self.stable_dt:
                _n, c_start, c_index = self._last_contacts
                m = forces.rigid_stiffest(c_start, n_nb, c_index, self._buffers["lam_obj"], D)
            if m > 0.0 and 2.0 / m < self.stable_dt:
                self.stable_dt = 2.0 / m
                self.stats["stable_dt"] = self.stable_dt
        if not self.subcycling:
            return None
        s = self._surf
        return _subcycle.lone_rates(self._pos, self._rad, self._buffers["lam"], D, n_nb, n_obj, s.kind,
                                    s.at(self.t), float(self.accuracy.max_move), self._clearance(),
                                    float(self.t), s.speed)

    def subcycle(self, t: float, y: np.ndarray, h: float, rows: np.ndarray, k: np.ndarray) -> int:
        """Write into ``k[rows]`` the mean velocities over ``(t, t + h)`` of the lone bubbles
        ``rows`` from positions ``y``, each advanced by substeps of its own; returns the number of
        substeps."""
        s = self._surf
        g = self._gravity if "gravity" in self._effects else _NO_GRAVITY
        acc = self.accuracy
        n = _subcycle.subcycle(rows, y, self._rad, h, s.kind, s.at(t), s.coef, s.velocity, g,
                               self._scene.foam.k_air, acc.cfl, acc.max_move, k)
        self.stats["subcycled"] += len(rows)
        self.stats["substeps"] += int(n)
        return int(n)

    def _buffer(self, name: str, shape: tuple, dtype=np.float64) -> np.ndarray:
        """A work array kept between evaluations (contents undefined), reallocated when the number
        of bubbles changes. Only the last evaluation's arrays are read afterwards (evaluate())."""
        buf = self._buffers.get(name)
        if buf is None or buf.shape != shape or buf.dtype != dtype:
            buf = self._buffers[name] = np.empty(shape, dtype)
        return buf

    def _zeros(self, name: str, n: int, dtype) -> np.ndarray:
        """Zeros of length ``n`` kept between evaluations, for arrays the pipeline hands on but
        never writes (the half list's empty contact graph, ``|NO_i|`` without surfaces)."""
        z = self._buffers.get(name)
        if z is None or len(z) != n or z.dtype != dtype:
            z = self._buffers[name] = np.zeros(n, dtype)
        return z

    def _inv_radii(self) -> np.ndarray:
        """``1 / r`` per bubble, recomputed only when the radii array is replaced (events and
        reordering replace it; nothing changes it in place)."""
        if getattr(self, "_inv_r_of", None) is not self._rad:
            self._inv_r = 1.0 / self._rad
            self._inv_r_of = self._rad
        return self._inv_r

    def _clearance(self) -> np.ndarray:
        """The bubbles' clearance records against the surfaces (forces.clearance_bound), kept
        between evaluations and started empty (``-inf``: look) whenever the radii array is
        replaced (events and reordering replace it, and with it the bubbles' order)."""
        if getattr(self, "_clear_of", None) is not self._rad:
            self._clear = np.zeros((len(self._rad), 5))
            self._clear[:, 4] = -np.inf
            self._clear_of = self._rad
        return self._clear

    def _box_array(self, t: float) -> np.ndarray:
        """The periodic box as the kernels read it at time ``t`` (foamlab/geometry/periodic.py)."""
        return NOT_PERIODIC if self._box is None else self._box.box_array(t)

    def _phase(self, name: str, t0: float) -> float:
        t1 = time.perf_counter()
        self.stats["phase_seconds"][name] += t1 - t0
        return t1

    def _bubble_forces(self, t, y, F, lam, explicit=False):
        """§4.1, §4.3: contacts from the Verlet list, repulsion, gravity, attraction.
        Returns the contact graph ``(n_nb, c_start, c_index)`` and, with ``explicit`` (a half
        list: the pass also works out the velocities ``F / k_air``), ``(v, bounds)`` of
        velocity.explicit_velocities_bounded, else None."""
        rad, n = self._rad, len(self._rad)
        f = self._scene.foam
        g = self._gravity if "gravity" in self._effects else _NO_GRAVITY
        n_nb = np.empty(n, np.int32)  # a new array each evaluation (_last_eval keeps it); filled below
        if n < 2:
            F[:] = g
            lam[:] = 0.0
            n_nb[:] = 0
            return (n_nb, self._zeros("c_start", n + 1, np.int64), _NO_CONTACTS), None
        t0 = time.perf_counter()
        if self._nl.update(y, rad, t=t):
            self.stats["neighbour_rebuilds"] += 1
        t0 = self._phase("neighbours", t0)
        nl = self._nl
        box = self._box_array(t)
        if nl.half:
            x_start, x_a, x_b = nl.cross(runs(n))
            v = np.empty((n, 3)) if explicit else None
            bounds = forces.repulsion_owned(y, rad, self._ids, nl.start, nl.index, x_start, x_a, x_b,
                                            f.k_r, g, F, lam, n_nb, box, self._tally(), f.k_air, v)
            self._phase("forces", t0)
            return (n_nb, self._zeros("c_start", n + 1, np.int64), _NO_CONTACTS), \
                (None if v is None else (v, bounds))
        c_index = np.empty(len(nl.index), np.int32)
        inv_n = self._buffer("inv_n", (n,))
        P = self._buffer("P", (n, forces.PACK))
        forces.find_contacts(y, rad, self._inv_radii(), nl.start, nl.index, n_nb, inv_n, c_index, box,
                             n >= forces.BRANCHLESS_MIN, P)
        k_a = f.k_a if "attraction" in self._effects else 0.0
        forces.contact_forces(P, self._ids, nl.start, n_nb, c_index, f.k_r, k_a, g, F, lam, box)
        self._phase("forces", t0)
        return (n_nb, nl.start, c_index), None

    def _tally(self) -> bool:
        """Whether the half-list pass must also sum each bubble's stiffness bound ``lam_i`` and
        contact count ``|NB_i|``: for a stable step (``cfl > 0``), for the surfaces (friction,
        lone bubbles), under a periodic box, and for :meth:`evaluate`, which reports ``|NB_i|``.
        Otherwise nothing reads them (``lam`` and ``|NB|`` stay 0, ``stable_dt`` infinite) and
        the pass skips four of its ten updates a pair."""
        return (self._control.cfl > 0 or self._surf.count > 0 or self._box is not None
                or self._evaluating)

    def _object_forces(self, t, y, n_nb, F, D, lam):
        """§4.2: object repulsion and attraction into ``F``, friction into ``F`` and ``D``.
        Returns ``|NO_i|``."""
        n = len(self._rad)
        if not self._surf.count:
            return self._zeros("n_obj", n, np.int32)
        t0 = time.perf_counter()
        s = self._surf
        n_obj = np.empty(n, np.int32)
        self._obj_bound = float(forces.object_forces(y, self._rad, n_nb, s.kind, s.at(t), s.coef,
                                                     s.velocity, F, D, n_obj, lam,
                                                     self._buffer("lam_obj", (n,)), self._clearance(),
                                                     float(t), s.speed))
        self._phase("objects", t0)
        return n_obj

    def _solve_velocities(self, b, D, contacts, lam, n_obj, done=None):
        """§4.4: explicit when ``k_v = 0``, else Jacobi, CG or Chebyshev warm-started from the last
        solution; returns the velocities and, from the explicit pass, forces.stiffest's two
        figures (else None). ``done``: the velocities and figures the half-list pass worked out
        (see :meth:`_bubble_forces`), taken as they are."""
        t0 = time.perf_counter()
        self.stats["evaluations"] += 1
        n_nb, c_start, c_index = contacts
        n = len(D)
        k_v = self._scene.foam.k_v
        bounds = None
        if done is not None:
            v, bounds = done
        elif "viscosity" in self._effects and n > 1:
            acc = self.accuracy
            if acc.solver == "cg":  # from the last solution into a new array, in the first pass
                v = np.empty((n, 3))
                start = self._v_last if len(self._v_last) == n else np.zeros((n, 3))
                it, res = velocity.cg(b, D, n_nb, c_start, c_index, k_v, v, acc.solver_tol,
                                      acc.cg_max_iter, start=start)
            elif acc.solver == "jacobi":
                v = self._vel_guess(n)
                it, res = velocity.jacobi(b, D, n_nb, c_start, c_index, k_v, v, acc.jacobi_sweeps)
            else:
                v = self._vel_guess(n)
                it, res = velocity.chebyshev(b, D, n_nb, c_start, c_index, k_v, v, acc.solver_tol,
                                             acc.cg_max_iter)
            self.stats["solver_iterations"] = it
            self.stats["solver_iterations_total"] += it
            self.stats["residual"] = res
        else:
            v = np.empty((n, 3))
            bounds = velocity.explicit_velocities_bounded(b, D, v, lam, n_nb, n_obj, self.subcycling,
                                                          self._rad)
        self._v_last = v
        self._phase("velocity", t0)
        return v, bounds

    def _vel_guess(self, n):
        """The solver's start: the last solution (extrapolating from the two last solves in time
        was measured to save no iterations: contacts make the velocities change unevenly)."""
        v = self._v_last
        return v.copy() if len(v) == n else np.zeros((n, 3))

    def note_move(self, moved: float) -> None:
        """The integrator's ``max_i |y_new_i - y_i| / r_i`` of the step it accepts next
        (foamlab/sim/integrators.py advance); :meth:`accept` hands it to the neighbour list."""
        self._step_move = moved

    def accept(self, t: float, y: np.ndarray, h: float, v: np.ndarray | None = None) -> None:
        """Commit a step: centres that crossed an object surface are put back on it (docs/model.md),
        then new positions, their mean velocity over the step (``v`` from the integrator, unless a
        centre was put back), then events."""
        kept = 0
        if self._surf.count:
            kept = forces.keep_free(y, self._surf.kind, self._surf.at(t), self._rad, self._clearance(),
                                    float(t), self._surf.speed)
            if kept:
                self.stats["kept_inside"] += int(kept)
                self.version += 1  # the last stage was evaluated before the correction
                self._restamp_history()  # ab2's last evaluation was taken before the step: valid
        # a centre put back moved further than the integrator measured: the list checks again
        self._nl.note_step(self._pos, y, self._step_move if not kept else math.inf)
        self._step_move = math.inf
        self._vel = v if v is not None and not kept else step_velocity(y, self._pos, h)
        self._pos = y
        self.t = t
        if "rupture" in self._effects or "sources" in self._effects:
            t0 = time.perf_counter()
            self._events(h)
            self.stats["phase_seconds"]["events"] += time.perf_counter() - t0
        self._maybe_reorder()
        self._publish()
        if self._pending:
            self._apply_pending()

    def _events(self, h: float) -> None:
        f = self._scene.foam
        changed = False
        if "rupture" in self._effects and len(self._rad):
            keep = events.rupture_mask(self.rng, len(self._rad), f.rupture_rate, h)
            if not keep.all():
                self.stats["ruptured"] += int((~keep).sum())
                if self._rank is not None:  # the survivors' places in the caller's order
                    kept = np.zeros(len(keep), bool)
                    kept[self._rank[keep]] = True
                    self._rank = (np.cumsum(kept) - 1)[self._rank[keep]]
                self._pos, self._rad = self._pos[keep], self._rad[keep]
                self._vel, self._ids = self._vel[keep], self._ids[keep]
                if len(self._v_last) == len(keep):
                    self._v_last = self._v_last[keep]
                self._carry_history(keep=keep)
                changed = True
        if "sources" in self._effects:
            p, r = events.new_bubbles(self.rng, f.sources, 1.0, h)
            if len(r):
                m = len(r)
                self.stats["born"] += m
                ids = np.arange(self._next_id, self._next_id + m, dtype=np.int64)
                self._next_id += m
                self._pos = np.concatenate([self._pos, p])
                self._rad = np.concatenate([self._rad, r])
                self._vel = np.concatenate([self._vel, np.zeros((m, 3))])
                if self._rank is not None:  # newborns come last in the caller's order
                    self._rank = np.concatenate([self._rank, np.arange(len(self._rad) - m,
                                                                       len(self._rad))])
                self._ids = np.concatenate([self._ids, ids])
                if len(self._v_last) == len(self._rad) - m:
                    self._v_last = np.concatenate([self._v_last, np.zeros((m, 3))])
                self._carry_history(born=m)
                changed = True
        if changed:
            self._nl.invalidate()
            self.version += 1
            self._restamp_history()

    def _maybe_reorder(self) -> None:
        """Renew the spatial order of the arrays (see REORDER_MIN) if the current one is scattered:
        checked at the first step of a large foam, then every REORDER_EVERY neighbour rebuilds.
        The list is rebuilt for the new order."""
        n = len(self._rad)
        rebuilds = self.stats["neighbour_rebuilds"]
        if n < REORDER_MIN or rebuilds < self._reorder_at:
            return
        self._reorder_at = rebuilds + REORDER_EVERY
        where = self._pos if self._box is None else self._box.wrap(self._pos, self.t)[0]
        perm = spatial_order(where, 2.0 * float(self._rad.max()) + self._nl.skin)
        # only a clearly scattered order is worth it: a lattice-like one (a packing's own) steps
        # as fast as the cell order or faster, and costs a rebuild to change
        where = np.ascontiguousarray(where, dtype=np.float64)
        if order_scatter(where, _NO_ORDER) <= REORDER_GAIN * order_scatter(where, perm):
            return
        self._pos, self._rad, self._ids = self._pos[perm], self._rad[perm], self._ids[perm]
        self._vel = self._vel[perm]
        if len(self._v_last) == n:
            self._v_last = self._v_last[perm]
        self._rank = (np.arange(n) if self._rank is None else self._rank)[perm]
        self._carry_history(perm=perm)
        self._nl.invalidate()
        self.version += 1
        self._restamp_history()
        self.stats["reorders"] += 1

    def _carry_history(self, keep=None, born: int = 0, perm=None) -> None:
        """Keep ab2's last evaluation (foamlab/sim/integrators.py) the foam's own as its bubbles
        change: ruptured ones' rows dropped (``keep``, a mask), ``born`` newborns appended (they
        have none: they step with Euler's step, as subcycled bubbles do after a substepped step),
        or the rows reordered (``perm``). A rupture or a newborn changes its neighbours' velocities
        at once, as a contact that begins or ends does: the method steps over such jumps anyway.
        Call before the version changes; :meth:`_restamp_history` after."""
        last = self.ab_last
        n_old = len(self._rad) + (0 if keep is None else int((~keep).sum())) - born
        if last is None or last[2] != self.version or len(last[0]) != n_old:
            self.ab_last = None
            return
        k, h, v, rows = last
        rows = np.zeros(0, np.int64) if rows is None else np.asarray(rows, np.int64)
        if keep is not None:
            new_index = np.cumsum(keep) - 1
            k, rows = k[keep], new_index[rows[keep[rows]]]
        if born:
            rows = np.concatenate([rows, np.arange(len(k), len(k) + born)])
            k = np.concatenate([k, np.zeros((born, 3))])
        if perm is not None:
            where = np.empty(len(perm), np.int64)
            where[perm] = np.arange(len(perm))
            k, rows = k[perm], np.sort(where[rows])
        self.ab_last = (k, h, v, rows)

    def _restamp_history(self) -> None:
        """The last step's first evaluation (``ab2``, foamlab/sim/integrators.py) stays the foam's
        own after a change that leaves the unknowns as they are (a centre put back on a surface)."""
        if self.ab_last is not None and len(self.ab_last[0]) == len(self._rad):
            self.ab_last = self.ab_last[:2] + (self.version,) + self.ab_last[3:]

    def _publish(self) -> None:
        self._snapshot = (self._pos, self._rad, self._vel, self._ids, self.t, self._rank)
        self.stats["count"] = len(self._rad)
        self.stats["time"] = self.t


_NO_ORDER = np.zeros(0, np.int64)
_NO_GRAVITY = np.zeros(3)
_NO_CONTACTS = np.zeros(0, np.int32)


def _unsort(a: np.ndarray, rank) -> np.ndarray:
    """A copy of per-bubble array ``a`` in the caller's order (``rank``: see Simulator._rank)."""
    if rank is None:
        return a.copy()
    out = np.empty_like(a)
    out[rank] = a
    return out


def _source_mean_radius(scene: Scene) -> float:
    rs = [s.radius_mean for s in scene.foam.sources]
    return float(np.mean(rs)) if rs else 1.0


def _changed_scene(scene: Scene, changes: dict) -> Scene:
    """The scene with live parameter changes, validated like a preset (errors name the field)."""
    d = scene.to_dict()
    foam = d["foam"]
    for k, v in changes.items():
        if k == "accuracy":
            d["accuracy"] = v if isinstance(v, (str, dict)) else msgspec.to_builtins(v)
        elif k == "source_rate":
            if not foam["sources"]:
                raise PresetError("foam.sources", "the scene has no sources to set a rate for")
            for s in foam["sources"]:
                s["rate"] = v
        elif k == "gravity":
            foam["gravity"] = np.asarray(v, dtype=float).reshape(-1).tolist() \
                if isinstance(v, (list, tuple, np.ndarray)) else v
        else:
            foam[k] = float(v) if isinstance(v, (int, np.integer, np.floating)) \
                and not isinstance(v, bool) else v
    return Scene.from_dict(d)
