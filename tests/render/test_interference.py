"""Interference colours of a soap film (foamlab.render.interference) against outside references.

* ``tmm`` (Byrnes' transfer-matrix code): the coherent spectral reflectance, s and p averaged;
* ``colour-science``: XYZ and linear sRGB of reflectance spectra, with its own CIE 1931 2-degree
  observer, D65, integration and XYZ -> sRGB conversion; the CIELAB hue sequence of the films;
* invariants: mirror white, the black film, the incoherent limit of thick films (the §5.1 shader's
  ``2R/(1+R)``), the band average against quadrature, and the shader table against direct evaluation.
"""

import math

import numpy as np
import pytest

colour = pytest.importorskip("colour")
pytestmark = pytest.mark.filterwarnings("ignore::colour.utilities.ColourRuntimeWarning")
tmm = pytest.importorskip("tmm")

from foamlab.render import interference as fi
from foamlab.render.shading import film_reflectance

W5 = fi.WAVELENGTHS_NM
W1 = np.arange(380.0, 781.0, 1.0)
CMFS = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"]
D65 = colour.SDS_ILLUMINANTS["D65"]
D65_XY = colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["D65"]


@pytest.fixture(scope="module")
def table():
    return fi.film_color_table()


def sd(wavelengths, values):
    return colour.SpectralDistribution(dict(zip(wavelengths, values)))


def colour_xyz(wavelengths, values, **kw):
    """colour-science's XYZ (scaled so that a mirror has Y = 1)."""
    return colour.sd_to_XYZ(sd(wavelengths, values), CMFS, D65, **kw) / 100.0


def colour_srgb_linear(xyz):
    return colour.XYZ_to_sRGB(xyz, apply_cctf_encoding=False)


def tmm_unpolarised(n, d, theta, lam):
    layers, thick = [1.0, n, 1.0], [np.inf, d, np.inf]
    return 0.5 * (tmm.coh_tmm("s", layers, thick, theta, lam)["R"]
                  + tmm.coh_tmm("p", layers, thick, theta, lam)["R"])


# ------------------------------------------------------------------------- spectral, vs tmm

@pytest.mark.parametrize("n", [1.33, 1.5])
def test_spectral_matches_tmm(n):
    angles = np.radians(np.arange(0.0, 86.0, 5.0))
    thicknesses = [0.0, 100.0, 173.0, 250.0, 400.0, 550.0, 700.0, 850.0, 1000.0]
    wavelengths = [380.0, 430.0, 500.0, 555.0, 620.0, 700.0, 780.0]
    ref = np.array([[[tmm_unpolarised(n, d, th, lam) for lam in wavelengths] for d in thicknesses]
                    for th in angles])
    mine = fi.film_reflectance_spectral(np.array(thicknesses)[None, :, None],
                                        np.cos(angles)[:, None, None],
                                        np.array(wavelengths)[None, None, :], ior=n)
    assert mine.shape == ref.shape
    np.testing.assert_allclose(mine, ref, rtol=0, atol=1e-10)


def test_spectral_matches_tmm_low_index_film_beyond_critical_angle():
    """n < 1 (complex cos theta_t past 53 degrees for n = 0.8): frustrated total reflection."""
    n = 0.8
    for th in np.radians([0.0, 30.0, 50.0, 55.0, 70.0, 85.0]):
        for d in [0.0, 20.0, 150.0, 600.0]:
            for lam in [400.0, 550.0, 700.0]:
                got = fi.film_reflectance_spectral(d, math.cos(th), lam, ior=n)
                assert abs(got - tmm_unpolarised(n, d, th, lam)) < 1e-10


def test_spectral_broadcasts_and_returns_float_for_scalars():
    d = np.linspace(0.0, 900.0, 7)[:, None]
    lam = W5[None, ::10]
    out = fi.film_reflectance_spectral(d, 0.7, lam)
    assert out.shape == (7, 9)
    assert out[3, 4] == fi.film_reflectance_spectral(float(d[3, 0]), 0.7, float(lam[0, 4]))
    assert isinstance(fi.film_reflectance_spectral(300.0, 1.0, 550.0), float)
    # the sign of the cosine does not matter (a ray from the other side)
    np.testing.assert_array_equal(fi.film_reflectance_spectral(d, -0.7, lam), out)


def test_invalid_arguments_raise():
    with pytest.raises(ValueError):
        fi.film_reflectance_spectral(-1.0, 1.0, 500.0)
    with pytest.raises(ValueError):
        fi.film_reflectance_spectral(100.0, 1.5, 500.0)
    with pytest.raises(ValueError):
        fi.film_reflectance_spectral(100.0, 1.0, 0.0)
    with pytest.raises(ValueError):
        fi.film_reflectance_spectral(100.0, 1.0, 500.0, ior=0.0)
    with pytest.raises(ValueError):
        fi.film_color(np.nan, 1.0)
    with pytest.raises(ValueError):
        fi.film_color_table(n_thickness=1)
    with pytest.raises(ValueError):
        fi.reflectance_to_xyz(np.ones(80))


# ---------------------------------------------------------------------- colorimetry, vs colour

def test_tables_are_colours_cie_tables():
    """Our 5 nm tables are the CIE's (CIE 15's 6-decimal observer, the 4-decimal D65) and agree
    with colour-science's data sets (CVRL's 7-significant-digit observer) to rounding."""
    np.testing.assert_allclose(fi.CMF_XYZ, CMFS[W5], rtol=0, atol=5e-7)
    np.testing.assert_allclose(fi.D65_SPD, D65[W5], rtol=0, atol=1e-9)
    np.testing.assert_allclose(fi.XYZ_TO_SRGB, colour.RGB_COLOURSPACES["sRGB"].matrix_XYZ_to_RGB,
                               rtol=0, atol=1e-12)


def test_xyz_same_5nm_sum_as_colour():
    """colour's 'Integration' method restricted to our 380..780 nm / 5 nm shape is the same sum
    as ours: the only difference is the observer's rounding (< 5e-7 a sample), so 1e-7."""
    shape = colour.SpectralShape(380, 780, 5)
    spectra = [np.full(81, 0.5), np.linspace(0.0, 1.0, 81)]
    spectra += [fi.film_reflectance_spectral(d, c, W5) for d in (120.0, 260.0, 700.0) for c in (1.0, 0.4)]
    for r in spectra:
        ref = colour_xyz(W5, r, method="Integration", shape=shape)
        np.testing.assert_allclose(fi.reflectance_to_xyz(r), ref, rtol=0, atol=1e-7)


def test_xyz_and_srgb_agree_with_colours_own_integration():
    """colour's default (ASTM E308) on 1 nm spectra over its full observer range (360..830 nm,
    our spectrum extended at its ends), Sprague-interpolated tables, then its XYZ_to_sRGB, each
    normalised by its own mirror. Ours is a 5 nm sum over 380..780 nm. The difference is the
    quadrature error of a 5 nm sum on R S x-bar (the films' fringes are >= 90 nm wide up to 1 um,
    D65 and the observer have structure at 5-10 nm) plus the observer's tails beyond 780 nm and
    below 380 nm (~2e-5 of Y). Measured: <= 2.5e-4 in XYZ, <= 6.5e-4 in band-averaged sRGB. The
    tolerance, 1e-3 (a quarter of an 8-bit step of linear white), sits above that and far below
    any visible error; a constant spectrum, without quadrature error, is held to 1e-4."""
    mirror_xyz = colour_xyz(W1, np.ones(W1.size))
    np.testing.assert_allclose(mirror_xyz, fi.WHITE_XYZ, rtol=0, atol=1e-4)
    mirror_rgb = colour_srgb_linear(mirror_xyz)

    half = colour_xyz(W1, np.full(W1.size, 0.5))
    np.testing.assert_allclose(fi.reflectance_to_xyz(np.full(81, 0.5)), half, rtol=0, atol=1e-4)
    np.testing.assert_allclose(fi.reflectance_to_rgb(np.full(81, 0.5)),
                               colour_srgb_linear(half) / mirror_rgb, rtol=0, atol=1e-4)

    for cos in (1.0, 0.5, 0.2):
        for d in (50.0, 120.0, 200.0, 300.0, 500.0, 1000.0):
            ref_xyz = colour_xyz(W1, fi.film_reflectance_spectral(d, cos, W1))
            mine = fi.reflectance_to_xyz(fi.film_reflectance_spectral(d, cos, W5))
            np.testing.assert_allclose(mine, ref_xyz, rtol=0, atol=1e-3)
            ref_rgb = colour_srgb_linear(ref_xyz) / mirror_rgb
            np.testing.assert_allclose(fi.film_color(d, cos), ref_rgb, rtol=0, atol=1e-3)
            np.testing.assert_allclose(fi.film_color(d, cos, band_average=False), ref_rgb,
                                       rtol=0, atol=1e-3)


# ------------------------------------------------------------------------------- invariants

def test_mirror_is_white_and_thickness_zero_is_black():
    np.testing.assert_allclose(fi.reflectance_to_rgb(np.ones(81)), [1.0, 1.0, 1.0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(fi.xyz_to_rgb(fi.WHITE_XYZ), [1.0, 1.0, 1.0], rtol=0, atol=1e-12)
    cos = np.array([0.0, 0.05, 0.3, 0.7, 1.0])
    assert np.all(fi.film_color(0.0, cos) == 0.0)
    assert np.all(fi.film_color(0.0, cos, band_average=False) == 0.0)
    assert np.all(fi.film_reflectance_spectral(0.0, cos[:, None], W5) == 0.0)
    # thin films go black continuously: the black film
    assert np.all(fi.film_color(2.0, 1.0) < 1e-3)


def test_band_average_is_the_bin_mean():
    """The closed-form bin mean against brute-force quadrature (uniform in phase, i.e. in 1/lambda,
    midpoint rule with 20,000 nodes a bin) of the spectral reflectance, thin to very thick films."""
    lam = np.array([380.0, 555.0, 780.0])
    for cos in (1.0, 0.45, 0.03):
        for d in (1.0, 300.0, 4000.0, 50_000.0):
            for l0 in lam:
                lo, hi = l0 - 2.5, l0 + 2.5
                m = 20_000
                inv = 1.0 / hi + (np.arange(m) + 0.5) / m * (1.0 / lo - 1.0 / hi)
                brute = fi.film_reflectance_spectral(d, cos, 1.0 / inv).mean()
                c = np.array([[cos]])
                n = 1.33
                ct = np.sqrt(1 - (1 - c * c) / n**2)
                rs = (c - n * ct) / (c + n * ct)
                rp = (n * c - ct) / (n * c + ct)
                ph = fi._band_phases(2 * np.pi * n * d * ct, np.array([[lo]]), np.array([[hi]]))
                band = 0.5 * (fi._airy_band(rs**2, ph) + fi._airy_band(rp**2, ph))
                assert abs(band[0, 0] - brute) < 1e-7, (cos, d, l0)


@pytest.mark.parametrize("cos", [1.0, 0.5, 0.15])
def test_thick_film_tends_to_the_incoherent_grey(cos):
    """Many fringes a band: the colour approaches the §5.1 shader's 2R/(1+R) (per polarisation,
    then averaged) grey. Band-averaged 5 nm bins get there (measured within 0.5%); without the
    band average, point samples 5 nm apart alias the ~2 nm fringes of a 50 um film."""
    grey = film_reflectance(cos)
    for d in (50_000.0, 200_000.0):
        rgb = fi.film_color(d, cos)
        np.testing.assert_allclose(rgb, grey, rtol=0.03)
    # the spectral function itself, averaged over exactly 40 fringes (delta = K / lambda spans
    # 40 pi; midpoint rule, uniform in 1/lambda), is 2R/(1+R) per polarisation, averaged
    for th in (0.0, 40.0, 70.0):
        c = math.cos(math.radians(th))
        k = 2 * math.pi * 1.33 * 30_000.0 * math.sqrt(1 - (1 - c * c) / 1.33**2)
        m = 200_000
        inv = 1 / 560.0 + (np.arange(m) + 0.5) / m * (40 * math.pi / k)
        np.testing.assert_allclose(fi.film_reflectance_spectral(30_000.0, c, 1 / inv).mean(),
                                   film_reflectance(c), rtol=1e-6)


def _lch(xyz):
    return colour.Lab_to_LCHab(colour.XYZ_to_Lab(xyz, D65_XY))


def test_first_order_hue_sequence_matches_colour():
    """Newton's first order in reflection: black, a pale yellow-white near 100-150 nm, through
    orange and red to magenta, violet and blue near 200-250 nm (normal incidence; at 60 degrees the
    same sequence moves to thicker films, 1/cos theta_t, blue-magenta near 260-300 nm). Hues are
    CIELAB hue angles from colour-science's own XYZ (1 nm, ASTM E308) of the film's spectrum; ours
    (from film_color's sRGB, back to XYZ by colour) must give the same hues and the same order."""
    d = np.arange(110.0, 261.0, 10.0)
    ref_xyz = np.array([colour_xyz(W1, fi.film_reflectance_spectral(t, 1.0, W1)) for t in d])
    ref = _lch(ref_xyz)
    rgb = fi.film_color(d, 1.0)
    mine = _lch(colour.sRGB_to_XYZ(rgb * fi.WHITE_RGB, apply_cctf_decoding=False))
    dh = (mine[:, 2] - ref[:, 2] + 180.0) % 360.0 - 180.0
    assert np.all(np.abs(dh) < 2.0), dh
    # hue turns one way: yellow (~100) -> orange -> red (~30) -> magenta (~330) -> blue (~250)
    hue = np.unwrap(np.radians(ref[:, 2]))
    assert np.all(np.diff(hue) < 0.0)
    by_d = dict(zip(d, zip(ref[:, 1], ref[:, 2], rgb)))
    for t in (120.0, 130.0, 140.0, 150.0):  # warm, pale yellow: R >= G > B
        chroma, h, (r, g, b) = by_d[t]
        assert 80.0 <= h <= 110.0 and chroma < 30.0 and r >= g > b, (t, chroma, h)
    assert by_d[110.0][0] < 8.0  # almost white
    for t in (200.0, 210.0, 220.0, 230.0, 240.0, 250.0):  # blue-magenta: B the largest channel
        chroma, h, (r, g, b) = by_d[t]
        assert 245.0 <= h <= 330.0 and b > r and b > g and chroma > 20.0, (t, chroma, h)
    # 60 degrees
    for t in (270.0, 280.0, 290.0, 300.0):
        xyz = colour_xyz(W1, fi.film_reflectance_spectral(t, 0.5, W1))
        h = _lch(xyz)[2]
        r, g, b = fi.film_color(t, 0.5)
        assert 245.0 <= h <= 335.0 and b > g, (t, h)


def test_colours_stay_near_the_gamut(table):
    """Saturated colours leave [0, 1] and are left as they are (the renderer clamps after tone
    mapping): a little at normal incidence, more at 70-85 degrees, where the faces reflect more."""
    rgb = fi.film_color(np.linspace(0.0, 2000.0, 401), 1.0)
    assert -0.03 < rgb.min() < 0.0 and rgb.max() < 0.11
    assert -0.15 < table.rgb.min() < -0.05 and 1.0 < table.rgb.max() < 1.25


# ---------------------------------------------------------------------------- shader table

def test_table_lookup_matches_direct_evaluation(table):
    rng = np.random.default_rng(12)
    n = 6000
    m = n // 3  # anywhere; thin films off grazing; grazing off thin films
    t = np.concatenate([rng.uniform(0, 2000, n), rng.uniform(0, 40, m), rng.uniform(20, 2000, m)])
    c = np.concatenate([rng.uniform(0, 1, n), rng.uniform(0.1, 1, m), rng.uniform(0, 0.1, m)])
    keep = ~((t < 20.0) & (c < 0.1))  # the documented grazing black-film corner
    t, c = t[keep], c[keep]
    err = np.abs(fi.film_color_lookup(table, t, c) - fi.film_color(t, c))
    assert err.max() < 1e-3
    # at the grid's nodes the table is the direct evaluation
    ti = np.linspace(0.0, table.t_max_nm, table.rgb.shape[0])[::97]
    cj = np.linspace(0.0, 1.0, table.rgb.shape[1])[::9] ** 2
    np.testing.assert_allclose(fi.film_color_lookup(table, ti[:, None], cj[None, :]),
                               fi.film_color(ti[:, None], cj[None, :]), rtol=0, atol=1e-12)


def test_numba_kernel_equals_numpy_lookup(table):
    rng = np.random.default_rng(3)
    t = np.concatenate([rng.uniform(-10, 2100, 300), [0.0, table.t_max_nm, 1e9, np.nan]])
    c = np.concatenate([rng.uniform(-1, 1, 300), [1.0, -1.0, 0.0, np.nan]])
    ref = fi.film_color_lookup(table, t, c)
    got = np.array([fi.lookup_rgb(table.rgb, table.t_max_nm, a, b) for a, b in zip(t, c)])
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-14)
    assert np.all(np.isfinite(got))
    # clamped beyond t_max, NaN counts as 0 (black)
    np.testing.assert_allclose(got[-2], table.rgb[-1, 0], rtol=0, atol=1e-14)
    assert got[-1].tolist() == [0.0, 0.0, 0.0]


# ------------------------------------------------------------------------------ in the §5 shader

def _one_bubble_scene(film_thickness):
    import foamlab

    render = {"lights": [], "environment": {"kind": "constant", "color": [1.0, 1.0, 1.0]},
              "film_thickness": film_thickness}
    return foamlab.Scene.from_dict({"version": 1, "foam": {"k_r": 1, "k_a": 0, "k_v": 0, "k_air": 1},
                                    "render": render})


def test_shaded_film_reflects_its_interference_colour():
    """A ray straight through one bubble: its entering film reflects film_color(t, 1) of the white
    environment, and lets 1 - luminance through."""
    from foamlab.render import shading_points
    from foamlab.state import FoamState

    t = 420.0
    sc = _one_bubble_scene({"top_nm": t, "bottom_nm": t, "jitter": 0.0})
    st = FoamState([[0.0, 0.0, 0.0]], [1.0])
    pts = shading_points(sc, st, [0.0, 0.0, -5.0], [0.0, 0.0, 1.0])
    films = [p for p in pts if p.kind == "film"]
    assert len(films) == 2
    want = fi.film_color(t, 1.0)
    np.testing.assert_allclose(films[0].color, want, atol=2e-3)
    lum = 0.2126 * want[0] + 0.7152 * want[1] + 0.0722 * want[2]
    assert films[0].alpha == pytest.approx(lum, abs=2e-3)
    assert np.ptp(films[0].color) > 0.01  # a colour, not the incoherent grey
    off = shading_points(_one_bubble_scene(None), st, [0.0, 0.0, -5.0], [0.0, 0.0, 1.0])
    grey = [p for p in off if p.kind == "film"][0].color
    assert np.ptp(grey) < 1e-12


def test_film_thickness_rule():
    spec = {"top_nm": 200.0, "bottom_nm": 800.0, "jitter": 0.0}
    p = np.array([[0, 0, 0.0], [0, 0, 1.0], [0, 0, 2.0]])
    t = fi.film_thicknesses(spec, p, [0, 1, 2], [0, 0, 1])
    np.testing.assert_allclose(t, [800.0, 500.0, 200.0])
    assert fi.film_thicknesses(spec, p[:1], [7], [0, 0, 1]) == pytest.approx([500.0])
    jit = dict(spec, jitter=0.25)
    a = fi.film_thicknesses(jit, np.zeros((200, 3)), np.arange(200), [0, 0, 1])
    b = fi.film_thicknesses(jit, np.zeros((200, 3)), np.arange(200), [0, 0, 1])
    np.testing.assert_array_equal(a, b)  # the same bubble keeps its thickness
    assert a.min() >= 500 * 0.75 and a.max() <= 500 * 1.25 and a.std() > 30


@pytest.mark.parametrize("value,field", [({"top_nm": 100}, "render.film_thickness.bottom_nm"),
                                         ({"top_nm": 100, "bottom_nm": -1}, "render.film_thickness.bottom_nm"),
                                         ({"top_nm": 9000, "bottom_nm": 1}, "render.film_thickness.top_nm"),
                                         ({"top_nm": 1, "bottom_nm": 1, "jitter": 2}, "render.film_thickness.jitter"),
                                         ({"top_nm": 1, "bottom_nm": 1, "age": 2}, "render.film_thickness.age"),
                                         ("thin", "render.film_thickness")])
def test_film_thickness_validation(value, field):
    from foamlab.errors import PresetError

    with pytest.raises(PresetError) as e:
        _one_bubble_scene(value)
    assert e.value.path == field
