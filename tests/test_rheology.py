"""The gravity number (foamlab/rheology.py): its scaling, and what it predicts about heaps."""

import math

import numpy as np
import pytest

from foamlab import Scene, Simulator
from foamlab import rheology as rh


def heap(g, k_a=16.0, count=300):
    """A 6 x 6 x 4 block of foam on a plate, gravity g straight down."""
    return Scene.from_dict({
        "name": "heap", "foam": {"k_r": 20.0, "k_a": k_a, "k_v": 4.0, "k_air": 0.05, "gravity": [0, 0, -g],
                                 "initial": {"count": count, "box": [[-3, -3, 0.5], [3, 3, 4.5]],
                                             "radius_mean": 0.5, "radius_std": 0.08, "seed": 3}},
        "objects": [{"kind": "plane", "point": [0, 0, 0], "normal": [0, 0, 1], "k_of": 1.0}]})


def height(state):
    return float(np.percentile(state.positions[:, 2], 98) + state.radii.mean())


def test_cohesion_scales_as_the_model_does():
    """Forces depend on overlaps relative to the radii only: c ~ k_r / r^2 at fixed k_a / k_r;
    no attraction, no cohesion; the table's points are met exactly."""
    c = rh.cohesion(10.0, 3.0, 0.5)
    assert rh.cohesion(20.0, 6.0, 0.5) == pytest.approx(2 * c)
    assert rh.cohesion(10.0, 3.0, 1.0) == pytest.approx(c / 4)
    assert rh.cohesion(5.0, 0.0, 0.7) == 0.0
    for kappa, c_t in rh.COHESION:
        assert rh.cohesion(1.0, kappa, rh.BENCH_MEAN_RADIUS) == pytest.approx(c_t)


def test_gravity_number_definition():
    sc = heap(0.1)
    st = sc.initial_state()
    gn = sc.gravity_number()
    h, n = rh.foam_extent(st.positions, st.radii, sc.foam.gravity)
    assert gn.height == pytest.approx(h)
    assert gn.number == pytest.approx(n * 0.1 * h / rh.cohesion(20.0, 16.0, float(st.radii.mean())))
    assert gn.hold_height == pytest.approx(gn.critical * gn.cohesion / gn.weight)
    assert 4.0 < gn.critical < 5.0
    assert math.isinf(heap(0.1, k_a=0.0).gravity_number().number)
    assert "liquid" in heap(0.1, k_a=0.0).gravity_number().hint
    assert heap(0.0).gravity_number().number == 0.0


def test_a_heap_below_the_threshold_stands_and_one_far_above_it_spreads():
    """issue 15: a heap with the gravity number below the threshold keeps >= 80 % of its height
    over 20 s, one well above it spreads."""
    low, high = heap(0.05), heap(1.5)
    assert low.gravity_number().number < 0.5 * rh.CRITICAL
    assert high.gravity_number().number > 4 * rh.CRITICAL
    for sc, keeps in ((low, True), (high, False)):
        h0 = height(sc.initial_state())
        h1 = height(Simulator(sc).advance(20.0))
        if keeps:
            assert h1 >= 0.8 * h0, (h0, h1)
        else:
            assert h1 < 0.6 * h0, (h0, h1)


def test_the_heap_preset_stands():
    import os

    sc = Scene.load(os.path.join(os.path.dirname(__file__), "..", "presets", "heap.json"))
    gn = sc.gravity_number()
    assert gn.number < rh.CRITICAL and "holds" in gn.hint
    assert f"{gn.number:.1f}" in sc.description


def test_the_heap_creeps_when_tilted_a_little_and_flows_when_tilted_far():
    """presets/heap.json on its rough plate (docs/model.md "Gravity number"): at 35 degrees the
    block keeps its shape (its top moves with its bottom), at 65 degrees it flows within itself."""
    import json
    import os

    with open(os.path.join(os.path.dirname(__file__), "..", "presets", "heap.json")) as f:
        d = json.load(f)
    g = float(np.linalg.norm(d["foam"]["gravity"]))
    shear = {}
    for deg in (35, 65):
        t = math.radians(deg)
        d["foam"]["gravity"] = [g * math.sin(t), 0.0, -g * math.cos(t)]
        st = Simulator(Scene.from_dict(d)).advance(20.0)
        z = st.positions[:, 2]
        top, bottom = z > np.percentile(z, 80), z < np.percentile(z, 20)
        shear[deg] = (st.velocities[top, 0].mean() - st.velocities[bottom, 0].mean(),
                      st.velocities[bottom, 0].mean())
    assert abs(shear[35][0]) < 0.01, shear
    assert shear[65][0] > 0.05 and shear[65][0] > 2 * shear[65][1], shear
