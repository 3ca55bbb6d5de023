"""Only the effects a scene calls for (issue 2, item 8)."""

import threading

import numpy as np
import pytest

from foamlab import PresetError, Simulator

from .helpers import random_foam, scene


def effects(foam, objects=()):
    return set(Simulator(scene(foam, objects), state=random_foam(50)).stats["effects"])


def test_effects_follow_the_scene():
    assert effects({}) == {"repulsion", "air"}
    assert effects({"k_a": 0.1}) == {"repulsion", "air", "attraction"}
    assert effects({"k_v": 0.1}) == {"repulsion", "air", "viscosity"}
    assert effects({"gravity": [0, 0, -1]}) == {"repulsion", "air", "gravity"}
    assert effects({"rupture_rate": 0.1}) == {"repulsion", "air", "rupture"}
    assert "objects" in effects({}, [{"kind": "plane", "k_of": 0.0}])
    assert "friction" not in effects({}, [{"kind": "plane", "k_of": 0.0}])
    assert "friction" in effects({}, [{"kind": "plane", "k_of": 0.5}])


def test_unused_phases_cost_nothing():
    sim = Simulator(scene({}), state=random_foam(300))
    sim.advance(0.2)
    ph = sim.stats["phase_seconds"]
    assert ph["objects"] == 0.0 and ph["events"] == 0.0 and ph["velocity"] > 0.0
    assert sim.stats["solver_iterations"] == 0
    assert ph["forces"] > 0.0


def test_pipeline_rebuilt_when_a_parameter_crosses_zero():
    sim = Simulator(scene({"k_v": 1.0}), state=random_foam(200))
    sim.advance(0.05)
    assert "viscosity" in sim.stats["effects"]
    sim.set_params(k_v=0.0, k_a=0.5)
    sim.advance(0.05)
    assert "viscosity" not in sim.stats["effects"] and "attraction" in sim.stats["effects"]
    assert sim.scene.foam.k_v == 0.0


def test_set_params_validates_and_names_the_field():
    sim = Simulator(scene({}), state=random_foam(20))
    with pytest.raises(PresetError, match="k_air"):
        sim.set_params(k_air=0.0)
    with pytest.raises(PresetError, match="k_r"):
        sim.set_params(k_r=float("nan"))
    with pytest.raises(PresetError, match="gravity"):
        sim.set_params(gravity=[0, 1])
    with pytest.raises(PresetError, match="bogus"):
        sim.set_params(bogus=1)
    with pytest.raises(PresetError, match="accuracy"):
        sim.set_params(accuracy="ultra")
    assert sim.scene.foam.k_air == 0.1  # nothing applied


def test_set_params_from_another_thread_while_advancing():
    sim = Simulator(scene({"k_v": 1.0, "gravity": [0, 0, -0.5]}), state=random_foam(400))
    done = threading.Event()
    errors = []

    def tweak():
        try:
            for k in range(200):
                sim.set_params(k_a=0.1 * (k % 3), gravity=[0, 0, -0.1 * (k % 5)])
        except Exception as e:  # pragma: no cover - reported below
            errors.append(e)
        done.set()

    th = threading.Thread(target=tweak)
    th.start()
    while not done.is_set():
        sim.advance(0.01)
    th.join()
    sim.advance(0.01)
    assert not errors
    assert sim.scene.foam.k_a == pytest.approx(0.1 * (199 % 3))
    assert np.all(np.isfinite(sim.state.positions))


def test_kept_arrays_follow_the_parameters_and_stay_unwritten():
    """The simulator keeps a few arrays between evaluations instead of making them anew: the drag
    without surfaces (``k_air`` everywhere), and zeros it hands on but never writes (the half
    list's empty contact graph, ``|NO_i|`` without surfaces). A changed ``k_air`` must reach the
    drag, and the zeros must stay zeros after many steps; with and without viscosity, serial and
    parallel kernels."""
    from foamlab.sim import _jit

    for n in (40, _jit.PARALLEL_MIN + 100):
        for foam in ({}, {"k_v": 1.0, "k_a": 0.2}):
            sim = Simulator(scene(foam), state=random_foam(n, box=6.0 * (n / 40) ** (1 / 3)))
            sim.advance(0.05)
            e = sim.evaluate()
            np.testing.assert_array_equal(e["drag"], np.full(n, 0.1))
            np.testing.assert_array_equal(e["n_obj"], np.zeros(n))
            sim.set_params(k_air=0.25)
            sim.advance(0.05)
            e = sim.evaluate()
            np.testing.assert_array_equal(e["drag"], np.full(n, 0.25))
            # the explicit velocities follow the new drag: v = b / k_air (no viscosity)
            if not foam:
                np.testing.assert_allclose(e["velocities"], e["b"] / 0.25, rtol=1e-12, atol=0)
            for name in ("c_start", "n_obj"):
                kept = sim._buffers.get(name)
                if kept is not None:
                    assert not kept.any(), name
