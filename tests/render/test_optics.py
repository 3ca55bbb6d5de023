"""§5.1 film reflectance against the Fresnel equations; §5.2 theta, cos^n, principal directions."""

import cmath
import math

import numpy as np
import pytest

from foamlab.render import film_reflectance
from foamlab.render.shading import (cos_power, plateau_theta, principal_direction2,
                                    principal_direction3, smallest_eigenvector)


def fresnel_amplitudes(theta_i, n):
    """Textbook Fresnel amplitude coefficients air -> index n (complex Snell, written anew)."""
    ci = math.cos(theta_i)
    ct = cmath.sqrt(1 - (math.sin(theta_i) / n) ** 2)
    rs = (ci - n * ct) / (ci + n * ct)
    rp = (n * ci - ct) / (n * ci + ct)
    return rs, rp


def film_by_series(theta_i, n, terms=5000):
    """Incoherent sum over the bounces inside a film: R + T^2 R (1 + R^2 + R^4 + ...), T = 1 - R."""
    out = []
    for r in fresnel_amplitudes(theta_i, n):
        R = abs(r) ** 2
        T = 1 - R
        out.append(R + sum(T * T * R * R ** (2 * k) for k in range(terms)))
    return 0.5 * (out[0] + out[1])


# anchors.md, optics table: one air/water interface, n = 1.33
ONE_INTERFACE = {0: 0.0201, 30: 0.0211, 45: 0.0275, 60: 0.0591, 75: 0.2114}


@pytest.mark.parametrize("deg", [0, 30, 45, 60, 75])
def test_single_interface_matches_anchor_table(deg):
    rs, rp = fresnel_amplitudes(math.radians(deg), 1.33)
    assert 0.5 * (abs(rs) ** 2 + abs(rp) ** 2) == pytest.approx(ONE_INTERFACE[deg], abs=6e-5)


@pytest.mark.parametrize("deg", [0, 10, 30, 45, 60, 75, 85, 89.5])
@pytest.mark.parametrize("n", [1.33, 1.5])
def test_film_reflectance_against_fresnel_series(deg, n):
    th = math.radians(deg)
    assert film_reflectance(math.cos(th), n) == pytest.approx(film_by_series(th, n), rel=1e-12, abs=1e-15)


def test_film_reflectance_normal_incidence_and_grazing():
    assert film_reflectance(1.0, 1.33) == pytest.approx(0.0393, abs=5e-5)  # model.md
    assert film_reflectance(0.0, 1.33) == pytest.approx(1.0)
    # per polarisation first, then averaged: lower than 2R/(1+R) of the averaged R at 60 degrees
    th = math.radians(60)
    rs, rp = fresnel_amplitudes(th, 1.33)
    R = 0.5 * (abs(rs) ** 2 + abs(rp) ** 2)
    assert film_reflectance(math.cos(th), 1.33) < 2 * R / (1 + R) * 0.99
    # arrays and the sign of cos
    a = film_reflectance(np.array([0.2, -0.2, 1.0]), 1.33)
    assert a.shape == (3,) and a[0] == a[1]
    with pytest.raises(ValueError, match="ior"):
        film_reflectance(0.5, -1.0)
    with pytest.raises(ValueError, match="cos_theta"):
        film_reflectance(1.5, 1.33)


def unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


@pytest.mark.parametrize("a_v, a_l, expect", [(30, 50, 20), (80, 10, 70), (45, 45, 0), (120, 30, 90)])
def test_theta_cone_geometry(a_v, a_l, expect):
    """d = z; v at angle a_v from d, l at angle a_l: theta = |a_v - a_l| whatever the azimuths."""
    d = np.array([0.0, 0.0, 1.0])
    for az_v, az_l in [(0, 0), (40, 200), (90, 310)]:
        v = [math.sin(math.radians(a_v)) * math.cos(math.radians(az_v)),
             math.sin(math.radians(a_v)) * math.sin(math.radians(az_v)), math.cos(math.radians(a_v))]
        l = [math.sin(math.radians(a_l)) * math.cos(math.radians(az_l)),
             math.sin(math.radians(a_l)) * math.sin(math.radians(az_l)), math.cos(math.radians(a_l))]
        th = plateau_theta(*v, *l, *d)
        assert math.degrees(th) == pytest.approx(expect, abs=1e-9)
        assert plateau_theta(*v, *l, *(-d)) == pytest.approx(th, abs=1e-12)  # d's sign is free


def test_theta_is_smallest_angle_to_the_scattering_cone():
    """Brute force: the smallest angle between v and directions on the cone around d of half-angle
    acos(l . d)."""
    rng = np.random.default_rng(1)
    for _ in range(20):
        d, v, l = unit(rng.normal(size=3)), unit(rng.normal(size=3)), unit(rng.normal(size=3))
        half = math.acos(l @ d)
        e1 = unit(np.cross(d, [0.3, 0.1, 0.9]))
        e2 = np.cross(d, e1)
        phi = np.linspace(0, 2 * np.pi, 20001)
        cone = (np.cos(half) * d[:, None] + np.sin(half) * (np.cos(phi) * e1[:, None] + np.sin(phi) * e2[:, None]))
        best = np.min(np.arccos(np.clip(v @ cone, -1, 1)))
        assert plateau_theta(*v, *l, *d) == pytest.approx(best, abs=1e-6)


def test_cos_power():
    assert cos_power(0.0, 8.0) == 1.0
    assert cos_power(math.radians(60), 3.0) == pytest.approx(0.125)
    assert cos_power(math.radians(100), 2.0) == 0.0
    assert cos_power(0.3, 0.0) == 1.0


def test_principal_direction_from_two_normals():
    a, b = unit([1, 0.2, 0]), unit([0.1, 1, 0.3])
    d = np.array(principal_direction2(*a, *b, 0.0, 0.0, 1.0))
    np.testing.assert_allclose(np.abs(d), np.abs(unit(np.cross(a, b))), atol=1e-12)
    # anti-parallel normals (a ray straight across a gap): d lies perpendicular to both and the ray
    d = np.array(principal_direction2(1, 0, 0, -1, 0, 0, 0.6, 0.8, 0.0))
    assert abs(d @ [1, 0, 0]) < 1e-12 and abs(np.linalg.norm(d) - 1) < 1e-12


def test_principal_direction_from_three_normals():
    rng = np.random.default_rng(2)
    for _ in range(50):
        ns = np.array([unit(rng.normal(size=3)) for _ in range(3)])
        d = np.array(principal_direction3(ns))
        w, V = np.linalg.eigh(ns.T @ ns)
        assert abs(abs(d @ V[:, 0]) - 1) < 1e-7
        assert np.sum((ns @ d) ** 2) == pytest.approx(w[0], abs=1e-10)
    # three coplanar normals (films around a border): d is exactly the plane's normal
    ns = np.array([unit([1, 0, 0]), unit([-0.5, 0.8, 0]), unit([-0.5, -0.8, 0])])
    assert abs(abs(np.array(principal_direction3(ns)) @ [0, 0, 1]) - 1) < 1e-12
    # degenerate: one repeated normal gives any perpendicular direction
    d = np.array(smallest_eigenvector(np.outer([0, 1, 0], [0, 1, 0]) * 3))
    assert abs(d @ [0, 1, 0]) < 1e-12 and abs(np.linalg.norm(d) - 1) < 1e-12


def test_power_by_squaring_equals_pow():
    from foamlab.render.shading import int_exponent, power

    c = np.linspace(1e-3, 1.0, 997)
    for n in (0.0, 1.0, 8.0, 37.0, 300.0, 1024.0, 8.5, 2000.0):
        ni = int_exponent(n)
        assert (ni >= 0) == (n <= 1024 and n == int(n)), n
        got = np.array([power(x, n, ni) for x in c])
        np.testing.assert_allclose(got, c ** n, rtol=1e-12 * max(n, 1.0), atol=1e-300)
