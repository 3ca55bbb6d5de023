"""Named accuracy levels: each a documented set of integrator, step, solver and neighbour skin.

| level    | integrator | step                    | velocity solver           | skin   | max move |
|----------|------------|-------------------------|---------------------------|--------|----------|
| draft    | euler      | dt 1/25 s, cfl 0.9      | CG to 1e-2, warm          | 0.5 r  | 0.3 r    |
| balanced | ab2        | dt 1/60 s, cfl 0.8      | CG to 3e-3                | 0.5 r  | 0.25 r   |
| accurate | rk23       | tol 1e-4 r (adaptive)   | CG to 1e-7                | 0.4 r  | 0.05 r   |

``balanced`` steps with the two-step Adams–Bashforth method (foamlab/sim/integrators.py): second
order from one velocity solve a step. Until 2026-12-18 it was Heun's method at dt 1/50 s; on
``bench sim``'s foam (N = 10,000, 0.2 s from the relaxed foam and from the fresh packing) Adams–
Bashforth at 1/60 s has Heun's error (5.5e-4 against 5.5e-4, 6.0e-4 against 6.4e-4) from 13
solves instead of 20; on the accuracy study's stiffer scenes, whose steps the stability limit
sets (Adams–Bashforth's is half Euler's and Heun's), it takes about as many solves (55 against 62,
43 against 46, 132 against 134) for about the same error (docs/performance.md).

The solver tolerances are the loosest that leave a level's error where it was: measured on the
accuracy study's three scenes (slide, jammed, dry; 0.3 s against rk45 at tol 1e-8), balanced with
CG to 3e-3 instead of 1e-3 had the same position error (-4 % to +0.6 %) at 0.85-0.90 x the time (CG
to 1e-2: 1.3 to 2 x the error), and accurate with CG to 1e-7 instead of 1e-8 the same error (to 4
digits) at 0.86-0.89 x the time (1e-6: up to 3 % more error). docs/accuracy.md has the sweeps
(rows "balanced, CG ..." and "accurate, CG ..."); in its dry scene Heun's step error dominates and
CG to 1e-2 would do as well, in slide it doubles the error.

Warm-started Jacobi sweeps (``"solver": "jacobi"``) are cheaper per solve but converge slowly on
a viscous foam (``k_v >> k_air``): ``bench accuracy`` measured 4 sweeps at 40x the error of CG to
1e-3 for the same time, so no level uses them by default.

With the fixed steps (draft, balanced) a lone bubble against an object takes substeps of its own
(``subcycle``, foamlab/sim/subcycle.py), so that it does not set the whole foam's step.

``r`` is the mean bubble radius at the start (skin) or each bubble's own radius (max move, tol).
A preset's ``accuracy`` can also be an object: ``{"level": "balanced", "dt": 0.002, ...}`` overrides
single settings (see ``foamlab.scene.AccuracySettings``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

from ..errors import PresetError


@dataclass(frozen=True)
class Accuracy:
    level: str
    integrator: str
    dt: float
    tol: float
    solver: str
    solver_tol: float
    jacobi_sweeps: int
    cg_max_iter: int
    skin: float       # as a fraction of the mean radius
    max_move: float   # as a fraction of each bubble's radius
    cfl: float
    subcycle: bool = True  # fixed steps: lone bubbles against objects take substeps (sim/subcycle.py)

    def as_dict(self) -> dict:
        return asdict(self)


LEVELS = {
    "draft": Accuracy("draft", "euler", 0.04, 1e-2, "cg", 1e-2, 4, 200, 0.5, 0.3, 0.9),
    "balanced": Accuracy("balanced", "ab2", 1 / 60, 1e-3, "cg", 3e-3, 8, 500, 0.5, 0.25, 0.8),
    "accurate": Accuracy("accurate", "rk23", 0.002, 1e-4, "cg", 1e-7, 20, 2000, 0.4, 0.05, 0.5, False),
}


def resolve(spec) -> Accuracy:
    """A level name, an ``AccuracySettings`` struct or a dict of settings -> :class:`Accuracy`."""
    if isinstance(spec, Accuracy):
        return spec
    if isinstance(spec, str):
        if spec not in LEVELS:
            raise PresetError("accuracy", f"unknown level {spec!r}; allowed: {', '.join(LEVELS)}")
        return LEVELS[spec]
    if isinstance(spec, dict):
        from ..scene import Scene

        spec = Scene.from_dict({"accuracy": spec}).accuracy
        if isinstance(spec, str):
            return LEVELS[spec]
    base = LEVELS[spec.level]
    changes = {f: getattr(spec, f) for f in base.as_dict() if f != "level"
               and getattr(spec, f, None) is not None}
    return replace(base, **changes)
