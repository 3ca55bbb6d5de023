"""The foam's elastic stress from the virial of its contact forces (docs/model.md "Stress").

For pair forces ``F_ij = -F_ji`` the mean stress over a volume ``V`` is (Irving and Kirkwood; in a
periodic box exact with minimum-image separations)

    sigma_ab = -(1/V) sum over pairs in contact (p_i - p_j)_a F_ij,b

with ``F_ij`` the repulsion plus attraction on i from j (§4.1), so a compressed foam has a positive
pressure ``P = -tr(sigma)/3`` and a foam sheared by ``+gamma`` (x velocity growing with y) resists
with a positive ``sigma_xy``. Only the contact (elastic) part is counted: the viscous coupling to the
neighbours' mean velocity is not a pair force (``k_v (v_j - v_i) / |NB_i|`` and its reverse differ
when ``|NB_i| != |NB_j|``), and the air drag acts on single bubbles; both add a part that grows with
the shear rate and vanishes at rest, where the yield stress is measured.
"""

from __future__ import annotations

import numpy as np

from . import forces


def elastic_stress(sim) -> dict:
    """See :meth:`foamlab.Simulator.stress`."""
    sim._apply_pending()
    pos, rad = sim._pos, sim._rad
    n = len(rad)
    f = sim._scene.foam
    box = sim._box
    if box is not None:
        volume = box.volume
    elif n:
        volume = float(np.prod(np.ptp(pos, axis=0) + 2.0 * rad.max()))
    else:
        volume = 1.0
    if n < 2:
        return {"sigma": np.zeros((3, 3)), "pressure": 0.0, "shear": 0.0, "contacts": 0,
                "z": 0.0, "volume": volume}
    # the contact graph at the current positions: one evaluation of the forces
    if sim._nl.half:  # a half list (no attraction, no viscosity): list both sides for find_contacts
        from .neighbours import NeighbourList

        nl = NeighbourList(sim._nl.skin, half=False, box=box)
        nl.build(pos, rad, sim.t)
    else:
        sim._nl.update(pos, rad, t=sim.t)
        nl = sim._nl
    barr = sim._box_array(sim.t)
    n_nb = np.zeros(n, np.int32)
    inv_n = np.empty(n)
    c_index = np.empty(len(nl.index), np.int32)
    forces.find_contacts(pos, rad, 1.0 / rad, nl.start, nl.index, n_nb, inv_n, c_index, barr, False,
                         np.empty((n, forces.PACK)))
    k_a = f.k_a if "attraction" in sim._effects else 0.0
    W = forces.pair_virial(pos, rad, 1.0 / rad, sim._ids, nl.start, n_nb, inv_n, c_index,
                           f.k_r, k_a, barr)
    sigma = -W / volume
    return {"sigma": sigma, "pressure": float(-np.trace(sigma) / 3.0), "shear": float(sigma[0, 1]),
            "contacts": int(n_nb.sum() // 2), "z": float(n_nb.mean()), "volume": volume}
