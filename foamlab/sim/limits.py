"""What a step must move through memory: the lower bound of issue 14 (``bench sim`` section 11).

A step's time is bounded below by the bytes it must read and write divided by the machine's
streaming bandwidth. :func:`step_bytes` counts them pass by pass for the pipeline a step runs with
attraction, viscosity and objects on (simulator.py: the Verlet list's contact pass, the force pass,
the object pass, the CG solve, the integrator's update; the neighbour build amortised), each array
read or written once a pass, at the dtypes the kernels use (positions, velocities and forces
float64 x 3; radii, ``1/r``, ``1/n``, drag float64; ids int64; list and contact indices int32;
list starts int64; counts int32). Gathers of a neighbour's data are assumed to hit the cache (the
bubbles are kept in spatial order), and a write is counted once (no write-allocate read): both
make it a lower bound. :func:`triad` is the bandwidth's yardstick (STREAM's triad).
"""

from __future__ import annotations

import numba as nb
import numpy as np

F8, I8, I4 = 8, 8, 4
V3 = 3 * F8  # one bubble's vector


@nb.njit(cache=True, parallel=True)
def triad(a, b, c, s):
    """``a = b + s c`` (STREAM's triad), in parallel."""
    for i in nb.prange(a.shape[0]):
        a[i] = b[i] + s * c[i]


def step_bytes(n: int, listed: int, contacts: int, evaluations: float, iterations: float,
               rebuilds: float, objects: bool = True) -> dict:
    """Bytes one step must move, by pass (a dict: ``contacts``, ``forces``, ``objects``, ``solver``,
    ``integrator``, ``neighbours``): ``n`` bubbles, ``listed`` entries of the (full) Verlet list,
    ``contacts`` entries of the contact graph (both directions), ``evaluations`` velocity
    evaluations a step (1 Euler and Adams–Bashforth, 2 Heun, more for the adaptive pairs), ``iterations`` CG iterations
    an evaluation, ``rebuilds`` neighbour builds a step."""
    e = float(evaluations)
    out = {}
    # find_contacts: pos, rad, 1/r, list starts, list -> contact indices (every slot written),
    # n_nb, 1/n, the bubble's record (six numbers)
    out["contacts"] = e * (n * (V3 + 2 * F8 + I8) + listed * I4 + listed * I4 + n * (I4 + F8 + 6 * F8))
    # contact_forces: records, starts, n_nb, contacts -> F, lam
    out["forces"] = e * (n * (6 * F8 + I8 + I4) + contacts * I4 + n * (V3 + F8))
    # object_forces: pos, rad, the clearance record (five numbers), n_nb -> n_obj, lam^o; the
    # bubbles by the surfaces also read and write F, D, lam (not counted: a lower bound)
    out["objects"] = e * n * (V3 + F8 + 5 * F8 + I4 + I4 + F8) if objects else 0.0
    # CG: the start pass (b, D, n_nb, starts, contacts, x0 -> x, 1/diag, diag, r, z, p, Ap), then per
    # iteration the product pass (n_nb, starts, diag, contacts, z, p, Ap -> p, Ap) and the update
    # pass (x, p, r, Ap, 1/diag -> x, r, z)
    start = n * (V3 + F8 + I4 + I8 + V3) + contacts * I4 + n * (2 * F8 + 5 * V3)
    product = n * (I4 + I8 + F8 + 3 * V3) + contacts * I4 + n * 2 * V3
    update = n * (4 * V3 + F8) + n * 3 * V3
    out["solver"] = e * (start + float(iterations) * (product + update))
    # the integrator: per evaluation about y + h v read, y written
    out["integrator"] = e * n * 3 * V3
    # a build: positions in, the binned copy (float32 x 4, cell ids, order), starts and the list out
    out["neighbours"] = float(rebuilds) * (n * (V3 + 16 + 12 + 4 + I8) + listed * I4)
    return out


def working_set_bytes(n: int, listed: int) -> int:
    """The distinct bytes a step touches: the per-bubble arrays of :func:`step_bytes` (positions,
    radii, 1/r, ids, list starts, counts, 1/n, forces, drag, stiffness, the records (eight
    numbers) and clearance records (five), the six CG vectors, the diagonal and its inverse, the
    velocities kept for the next solve) and the Verlet list with the contact indices in its slots."""
    per_bubble = 3 * V3 + 3 * F8 + I8 + I8 + I4 + F8 + F8 + F8 + 13 * F8 + 6 * V3 + 2 * F8
    return int(n * per_bubble + 2 * listed * I4)


def foam_counts(sim) -> dict:
    """The sizes :func:`step_bytes` needs, from a running ``Simulator``: bubbles, the Verlet list's
    entries, the contact graph's entries (``sum n_nb``, from one more evaluation) and whether
    objects are in play."""
    ev = sim.evaluate()
    return {"n": len(sim.radii), "listed": len(sim._nl.index), "contacts": int(np.sum(ev["n_nb"])),
            "objects": int(np.sum(ev["n_obj"]))}
