"""Interference colours of a soap film: a free-standing air / liquid / air layer.

Why films show colours (the paper, §3.5 "Optical Effects", with §3.4 on drainage, which thins the
films over time): light reflected at the film's front face interferes with light reflected once or
more at its back face. When the film's thickness is comparable to the wavelength of visible light,
some wavelengths are reinforced and others cancelled, and the film looks coloured (Newton's
colours); once it is much thinner than a wavelength, the two reflections cancel and the film turns
black (the "black film"); much thicker films show so many fringes across the visible band that
their colour averages out to the incoherent grey that the §5.1 shader uses (:func:`film_R` in
``shading.py``).

Spectral reflectance (:func:`film_reflectance_spectral`), Airy summation of the multiply reflected
waves, exact for one layer (Born & Wolf, *Principles of Optics*, 7th ed., §1.6.4 and §7.6.1). With
the angle of incidence ``theta`` in air (index 1), the film's index ``n``, its thickness ``d`` and
the vacuum wavelength ``lambda``:

* Snell: ``sin theta_t = sin theta / n``, ``cos theta_t = sqrt(1 - sin^2 theta / n^2)``;
* Fresnel amplitude coefficients at the air/film face,
  ``r_s = (cos theta - n cos theta_t) / (cos theta + n cos theta_t)``,
  ``r_p = (n cos theta - cos theta_t) / (n cos theta + cos theta_t)``;
  at the film/air face (Stokes) ``r' = -r``;
* phase thickness ``delta = 2 pi n d cos theta_t / lambda`` (half the round-trip phase);
* summing all reflected waves, ``r_film = (r + r' e^{2 i delta}) / (1 + r r' e^{2 i delta})
  = r (1 - e^{2 i delta}) / (1 - r^2 e^{2 i delta})``, and with ``R = |r|^2``
  ``R_film = |r_film|^2 = F sin^2 delta / (1 + F sin^2 delta)``, ``F = 4 R / (1 - R)^2``
  (the Airy formula for reflection, Born & Wolf §7.6.1, whose phase is our ``2 delta``);
* unpolarised: ``(R_film,s + R_film,p) / 2``.

``d = 0`` gives exactly 0. Averaged over ``delta`` (a thick film, many fringes across the band),
``<F sin^2 / (1 + F sin^2)> = 1 - 1/sqrt(1 + F) = 2R / (1 + R)``, the incoherent value of
``film_R``, per polarisation. For ``n >= 1`` everything is real; for ``n < 1`` (a film of lower
index than its surroundings) the same formula is evaluated in complex arithmetic, which covers
frustrated total internal reflection beyond the critical angle.

Colour (:func:`film_color`): CIE 15:2004 colorimetry with the CIE 1931 2-degree standard observer
and the CIE standard illuminant D65, both tabulated below at 5 nm from 380 to 780 nm (the CIE's
5 nm tables of CIE 15:2004, also ISO/CIE 11664-1 and -2), by the 5 nm sum
``X = sum R(l) S(l) x(l) / sum S(l) y(l)`` (likewise Y, Z; a perfect mirror has ``Y = 1``), then
the sRGB matrix of IEC 61966-2-1 to linear RGB, and each channel divided by the mirror's, so that a
mirror is exactly (1, 1, 1) (the correction is below 1e-3: D65's 5 nm white is almost the sRGB
white). The result is linear (no sRGB transfer curve).

Out of gamut: saturated film colours leave [0, 1] (for water, -0.02 .. 0.10 at normal incidence;
-0.11 .. 1.19 at 70-85 degrees, where the faces reflect more and the colours are stronger). They
are left as they are (no clipping, no gamut mapping); the renderer clamps after tone mapping
(``image.tonemap``). A shader that composites with ``1 - R`` should take the transmittance from
the spectrum's luminance, not from a clamped channel.

Each 5 nm bin takes the bin's mean reflectance (closed form, :func:`_airy_band`) rather than the
value at its centre: a fringe is ``lambda^2 / (2 n d cos theta_t)`` wide, narrower than 10 nm at
380 nm from 5.4 um on, and point samples alias (a 50 um film comes out tinted, up to 30% off its
grey); bin means make thick films tend to the incoherent ``2R/(1+R)`` grey, and for films up to
1 um they differ from point samples by < 2e-4 (up to 60 degrees; ~1e-3 at grazing incidence,
where the fringes are sharp).

Tables for the shader (:func:`film_color_table`, :func:`film_color_lookup`, :func:`lookup_rgb`):
the colour on a grid of thickness ``0 .. t_max`` (uniform) and ``|cos theta|`` ``0 .. 1``
(quadratic, finer at grazing incidence), bilinear in between; a thickness beyond ``t_max`` is
clamped to ``t_max``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

# ------------------------------------------------------------------------ colorimetric tables

WAVELENGTHS_NM = np.arange(380.0, 781.0, 5.0)  # 81 samples, 380 .. 780 nm

# CIE 1931 2-degree colour matching functions x-bar, y-bar, z-bar at 5 nm (CIE 15:2004)
_CMF_X = [
    0.001368, 0.002236, 0.004243, 0.007650, 0.014310, 0.023190, 0.043510, 0.077630, 0.134380,
    0.214770, 0.283900, 0.328500, 0.348280, 0.348060, 0.336200, 0.318700, 0.290800, 0.251100,
    0.195360, 0.142100, 0.095640, 0.057950, 0.032010, 0.014700, 0.004900, 0.002400, 0.009300,
    0.029100, 0.063270, 0.109600, 0.165500, 0.225750, 0.290400, 0.359700, 0.433450, 0.512050,
    0.594500, 0.678400, 0.762100, 0.842500, 0.916300, 0.978600, 1.026300, 1.056700, 1.062200,
    1.045600, 1.002600, 0.938400, 0.854450, 0.751400, 0.642400, 0.541900, 0.447900, 0.360800,
    0.283500, 0.218700, 0.164900, 0.121200, 0.087400, 0.063600, 0.046770, 0.032900, 0.022700,
    0.015840, 0.011359, 0.008111, 0.005790, 0.004109, 0.002899, 0.002049, 0.001440, 0.001000,
    0.000690, 0.000476, 0.000332, 0.000235, 0.000166, 0.000117, 0.000083, 0.000059, 0.000042,
]
_CMF_Y = [
    0.000039, 0.000064, 0.000120, 0.000217, 0.000396, 0.000640, 0.001210, 0.002180, 0.004000,
    0.007300, 0.011600, 0.016840, 0.023000, 0.029800, 0.038000, 0.048000, 0.060000, 0.073900,
    0.090980, 0.112600, 0.139020, 0.169300, 0.208020, 0.258600, 0.323000, 0.407300, 0.503000,
    0.608200, 0.710000, 0.793200, 0.862000, 0.914850, 0.954000, 0.980300, 0.994950, 1.000000,
    0.995000, 0.978600, 0.952000, 0.915400, 0.870000, 0.816300, 0.757000, 0.694900, 0.631000,
    0.566800, 0.503000, 0.441200, 0.381000, 0.321000, 0.265000, 0.217000, 0.175000, 0.138200,
    0.107000, 0.081600, 0.061000, 0.044580, 0.032000, 0.023200, 0.017000, 0.011920, 0.008210,
    0.005723, 0.004102, 0.002929, 0.002091, 0.001484, 0.001047, 0.000740, 0.000520, 0.000361,
    0.000249, 0.000172, 0.000120, 0.000085, 0.000060, 0.000042, 0.000030, 0.000021, 0.000015,
]
_CMF_Z = [
    0.006450, 0.010550, 0.020050, 0.036210, 0.067850, 0.110200, 0.207400, 0.371300, 0.645600,
    1.039050, 1.385600, 1.622960, 1.747060, 1.782600, 1.772110, 1.744100, 1.669200, 1.528100,
    1.287640, 1.041900, 0.812950, 0.616200, 0.465180, 0.353300, 0.272000, 0.212300, 0.158200,
    0.111700, 0.078250, 0.057250, 0.042160, 0.029840, 0.020300, 0.013400, 0.008750, 0.005750,
    0.003900, 0.002750, 0.002100, 0.001800, 0.001650, 0.001400, 0.001100, 0.001000, 0.000800,
    0.000600, 0.000340, 0.000240, 0.000190, 0.000100, 0.000050, 0.000030, 0.000020, 0.000010,
    0.000000, 0.000000, 0.000000, 0.000000, 0.000000, 0.000000, 0.000000, 0.000000, 0.000000,
    0.000000, 0.000000, 0.000000, 0.000000, 0.000000, 0.000000, 0.000000, 0.000000, 0.000000,
    0.000000, 0.000000, 0.000000, 0.000000, 0.000000, 0.000000, 0.000000, 0.000000, 0.000000,
]
CMF_XYZ = np.array([_CMF_X, _CMF_Y, _CMF_Z]).T.copy()  # (81, 3)

# CIE standard illuminant D65, relative spectral power at 5 nm (CIE 15:2004)
D65_SPD = np.array([
    49.9755, 52.3118, 54.6482, 68.7015, 82.7549, 87.1204, 91.4860, 92.4589, 93.4318,
    90.0570, 86.6823, 95.7736, 104.8650, 110.9360, 117.0080, 117.4100, 117.8120, 116.3360,
    114.8610, 115.3920, 115.9230, 112.3670, 108.8110, 109.0820, 109.3540, 108.5780, 107.8020,
    106.2960, 104.7900, 106.2390, 107.6890, 106.0470, 104.4050, 104.2250, 104.0460, 102.0230,
    100.0000, 98.1671, 96.3342, 96.0611, 95.7880, 92.2368, 88.6856, 89.3459, 90.0062,
    89.8026, 89.5991, 88.6489, 87.6987, 85.4936, 83.2886, 83.4939, 83.6992, 81.8630,
    80.0268, 80.1207, 80.2146, 81.2462, 82.2778, 80.2810, 78.2842, 74.0027, 69.7213,
    70.6652, 71.6091, 72.9790, 74.3490, 67.9765, 61.6040, 65.7448, 69.8856, 72.4863,
    75.0870, 69.3398, 63.5927, 55.0054, 46.4182, 56.6118, 66.8054, 65.0941, 63.3828,
])

# XYZ (D65-relative, Y of white = 1) to linear sRGB, IEC 61966-2-1:1999 (the same 4-digit matrix
# colour-science uses for "sRGB")
XYZ_TO_SRGB = np.array([
    [3.2406, -1.5372, -0.4986],
    [-0.9689, 1.8758, 0.0415],
    [0.0557, -0.2040, 1.0570],
])

# reflectance spectrum (81 samples) -> XYZ: weights S(l) cmf(l) / sum S(l) y(l)
_XYZ_WEIGHTS = CMF_XYZ * D65_SPD[:, None] / float(np.dot(D65_SPD, CMF_XYZ[:, 1]))  # (81, 3)
WHITE_XYZ = _XYZ_WEIGHTS.sum(axis=0)  # a perfect mirror under D65: about (0.9504, 1, 1.0888)
WHITE_RGB = XYZ_TO_SRGB @ WHITE_XYZ  # the mirror's sRGB before normalisation, 1 +- 1e-3
# reflectance spectrum -> normalised linear sRGB in one product (columns sum to 1)
_RGB_WEIGHTS = (_XYZ_WEIGHTS @ XYZ_TO_SRGB.T) / WHITE_RGB  # (81, 3)


def reflectance_to_xyz(reflectance) -> np.ndarray:
    """XYZ (``Y = 1`` for a perfect mirror) of reflectance spectra sampled on
    :data:`WAVELENGTHS_NM` (the last axis, 81 samples) under D65, CIE 1931 2-degree observer, by
    the 5 nm sum of CIE 15: ``X = sum R S x-bar / sum S y-bar`` (likewise ``Y``, ``Z``)."""
    r = np.asarray(reflectance, dtype=np.float64)
    if r.shape[-1:] != WAVELENGTHS_NM.shape:
        raise ValueError(f"reflectance: last axis must have {WAVELENGTHS_NM.size} samples "
                         f"(380..780 nm every 5 nm), got shape {r.shape}")
    return r @ _XYZ_WEIGHTS


def xyz_to_rgb(xyz) -> np.ndarray:
    """Linear sRGB (IEC 61966-2-1 matrix), each channel divided by the D65 mirror's, so that
    :data:`WHITE_XYZ` maps to exactly (1, 1, 1). Out-of-gamut values are left as they are."""
    return (np.asarray(xyz, dtype=np.float64) @ XYZ_TO_SRGB.T) / WHITE_RGB


def reflectance_to_rgb(reflectance) -> np.ndarray:
    """:func:`xyz_to_rgb` of :func:`reflectance_to_xyz`: (..., 81) spectra to (..., 3) linear
    sRGB, a mirror (all ones) giving (1, 1, 1)."""
    r = np.asarray(reflectance, dtype=np.float64)
    if r.shape[-1:] != WAVELENGTHS_NM.shape:
        raise ValueError(f"reflectance: last axis must have {WAVELENGTHS_NM.size} samples "
                         f"(380..780 nm every 5 nm), got shape {r.shape}")
    return r @ _RGB_WEIGHTS


# ------------------------------------------------------------------------ spectral reflectance

def _check_ior(ior) -> float:
    if not (isinstance(ior, (int, float, np.floating, np.integer)) and not isinstance(ior, bool)
            and math.isfinite(ior) and ior > 0):
        raise ValueError(f"ior: must be a finite number > 0, got {ior!r}")
    return float(ior)


def _check_cos(cos_theta) -> np.ndarray:
    c = np.asarray(cos_theta, dtype=np.float64)
    if not np.all(np.isfinite(c)) or np.any(np.abs(c) > 1.0 + 1e-12):
        raise ValueError("cos_theta: must be finite and in [-1, 1]")
    return np.minimum(np.abs(c), 1.0)


def _check_thickness(thickness_nm) -> np.ndarray:
    d = np.asarray(thickness_nm, dtype=np.float64)
    if not np.all(np.isfinite(d)) or np.any(d < 0.0):
        raise ValueError("thickness_nm: must be finite and >= 0")
    return d


def _airy(r1, sin_delta):
    """``F sin^2 / (1 + F sin^2)`` written as ``4 R sin^2 / ((1 - R)^2 + 4 R sin^2)``, with 0 where
    it is 0/0 (a mirror-like face, ``R = 1`` at grazing incidence, and ``sin delta = 0``)."""
    num = 4.0 * r1 * sin_delta * sin_delta
    den = (1.0 - r1) ** 2 + num
    return np.divide(num, den, out=np.zeros(np.broadcast(num, den).shape), where=den > 0.0)


def _band_phases(k, lam_lo, lam_hi):
    """For the phase interval ``[a, b] = [k / lam_hi, k / lam_lo]`` of a wavelength bin:
    ``cos(a + b)``, ``sin(b - a)``, ``cos(b - a)`` and ``b - a`` (shared by s and p)."""
    a = k / lam_hi
    b = k / lam_lo
    w = b - a
    return np.cos(a + b), np.sin(w), np.cos(w), w


def _airy_band(r1, ph):
    """The mean of the Airy reflectance ``F sin^2 delta / (1 + F sin^2 delta)`` over a phase
    interval ``delta in [a, b]`` (a wavelength bin), in closed form; ``ph`` is
    :func:`_band_phases` of the interval.

    ``int dx / (1 + F sin^2 x) = (x + u(x)) / q`` with ``q = sqrt(1 + F) = (1 + R) / (1 - R)`` and
    ``u(x) = -arg(1 - R e^{2ix})`` (continuous: ``1 - R e^{2ix}`` has a positive real part), so
    the mean is ``2R / (1 + R) - (1 - R) / (1 + R) (u(b) - u(a)) / (b - a)``: the incoherent
    value plus a fringe term that vanishes as the bin covers many fringes. With ``P = a + b``,
    ``w = b - a``: ``u(b) - u(a) = arg((1 - R e^{2ia}) (1 - R e^{-2ib}))
    = atan2(2R sin w (cos P - R cos w), 1 - 2R cos P cos w + R^2 cos 2w)`` (exact: the two args
    lie in (-pi/2, pi/2)), free of cancellation for narrow bins; as ``w -> 0`` it tends to the
    value at the middle phase, ``2R (1 - cos P) / (1 - 2R cos P + R^2)``; ``w = 0`` (``d = 0``)
    gives 0.
    """
    cp, sw, cw, w = ph
    re = 1.0 - 2.0 * r1 * cp * cw + r1 * r1 * (2.0 * cw * cw - 1.0)
    im = 2.0 * r1 * sw * (cp - r1 * cw)
    frac = np.divide(np.arctan2(im, re), w, out=np.zeros(np.broadcast(im, w).shape), where=w > 0.0)
    out = (2.0 * r1 - (1.0 - r1) * frac) / (1.0 + r1)
    return np.where(w > 0.0, out, 0.0)


def _spectral(d, c, lam, n, band=None):
    """The unpolarised film reflectance for checked, broadcastable ``d`` (nm), ``c = |cos|``,
    ``lam`` (nm) and a scalar ``n``; with ``band = (lam_lo, lam_hi)`` (broadcastable like ``lam``)
    the mean over each wavelength bin instead of the value at ``lam`` (:func:`_airy_band`)."""
    shape = np.broadcast(d, c, lam).shape
    if n == 1.0:
        return np.zeros(shape)
    s2 = (1.0 - c * c) / (n * n)
    real = s2 <= 1.0  # always for n > 1; for n < 1 inside the critical angle
    ct = np.sqrt(np.maximum(1.0 - s2, 0.0))
    den_s = c + n * ct
    den_p = n * c + ct
    with np.errstate(divide="ignore", invalid="ignore"):  # 0/0 only at n < 1, grazing, critical
        rs = np.where(den_s > 0.0, (c - n * ct) / den_s, 1.0)
        rp = np.where(den_p > 0.0, (n * c - ct) / den_p, 1.0)
    k = (2.0 * np.pi * n) * d * ct  # delta = k / lambda
    if band is None:
        sd = np.sin(k / lam)
        out = 0.5 * (_airy(rs * rs, sd) + _airy(rp * rp, sd))
    else:
        ph = _band_phases(k, *band)
        out = 0.5 * (_airy_band(rs * rs, ph) + _airy_band(rp * rp, ph))
    out = np.broadcast_to(out, shape)
    if np.all(real):
        return np.array(out)
    # n < 1 beyond the critical angle: complex cos theta_t (Im > 0, the wave decays in the film);
    # no fringes there, so the value at the bin's wavelength stands for the bin
    ctc = np.sqrt((1.0 - s2).astype(np.complex128))
    e = np.exp((4j * np.pi * n) * d * ctc / lam)  # e^{2 i delta}
    tir = 0.0
    for r in ((c - n * ctc) / (c + n * ctc), (n * c - ctc) / (n * c + ctc)):
        num = r * (1.0 - e)
        den = 1.0 - r * r * e
        rf = np.divide(num, den, out=np.zeros(np.broadcast(num, den).shape, complex),
                       where=np.abs(den) > 0.0)
        tir = tir + 0.5 * (rf.real ** 2 + rf.imag ** 2)
    return np.where(real, out, tir)


def film_reflectance_spectral(thickness_nm, cos_theta, wavelength_nm, ior=1.33):
    """Coherent unpolarised reflectance of a free-standing air / liquid / air film.

    ``thickness_nm`` (>= 0) and ``wavelength_nm`` (> 0, vacuum) in nanometres, ``cos_theta`` the
    cosine of the angle of incidence in air (its absolute value is used), ``ior`` the film's
    (real, > 0) index of refraction. Arrays broadcast against each other; a float for scalars.

    Airy summation of all multiply reflected waves, exact for one layer (Born & Wolf §7.6.1):
    per polarisation ``R_film = F sin^2 delta / (1 + F sin^2 delta)``, ``F = 4R / (1 - R)^2``,
    ``R`` the single-face Fresnel reflectance, ``delta = 2 pi n d cos theta_t / lambda``; then the
    mean of s and p. Zero at ``d = 0``; averages to ``2R / (1 + R)`` per polarisation over many
    fringes (the §5.1 shader's incoherent ``film_R``). See the module docstring.
    """
    n = _check_ior(ior)
    c = _check_cos(cos_theta)
    d = _check_thickness(thickness_nm)
    lam = np.asarray(wavelength_nm, dtype=np.float64)
    if not np.all(np.isfinite(lam)) or np.any(lam <= 0.0):
        raise ValueError("wavelength_nm: must be finite and > 0")
    out = _spectral(d, c, lam, n)
    return float(out) if np.ndim(out) == 0 else out


# ------------------------------------------------------------------------------------ colour

_CHUNK = 256  # points a block in film_color: (256, 81) temporaries stay in cache (fastest here)


def film_color(thickness_nm, cos_theta, ior=1.33, *, band_average=True) -> np.ndarray:
    """Linear sRGB (..., 3) reflectance of the film under D65, a perfect mirror being (1, 1, 1).

    ``thickness_nm`` and ``cos_theta`` broadcast to the leading shape ``...``. The film's spectral
    reflectance in the 81 wavelength bins of 5 nm centred on 380, 385, .. 780 nm, weighted by D65
    and the CIE 1931 2-degree colour matching functions at the bins' centres and summed (CIE 15:
    ``X = sum R S x-bar / sum S y-bar``, likewise Y, Z), then the IEC 61966-2-1 sRGB matrix, each
    channel normalised by the mirror's (:func:`xyz_to_rgb`).

    ``band_average`` (default): ``R`` is each bin's mean (exact, closed form in the phase:
    :func:`_airy_band`), so thick films, whose fringes are narrower than a bin, come out as the
    incoherent grey instead of aliasing; for films up to 1 um it differs from the value at the
    bin's centre by < 2e-4 (up to 60 degrees; ~1e-3 at grazing incidence).
    ``band_average=False``: the value at the bin's centre (:func:`film_reflectance_spectral` on
    :data:`WAVELENGTHS_NM`), the plain 5 nm sum of CIE 15.

    Not clamped: saturated colours leave [0, 1] somewhat (see the module docstring); the renderer
    clamps after tone mapping. Thickness 0 gives exactly (0, 0, 0) (the black film).
    """
    n = _check_ior(ior)
    c = _check_cos(cos_theta)
    d = _check_thickness(thickness_nm)
    d, c = np.broadcast_arrays(d, c)
    shape = d.shape
    d, c = d.reshape(-1), c.reshape(-1)
    out = np.empty((d.size, 3))
    lam = WAVELENGTHS_NM[None, :]
    band = (lam - 2.5, lam + 2.5) if band_average else None
    for i in range(0, d.size, _CHUNK):
        sl = slice(i, i + _CHUNK)
        out[sl] = _spectral(d[sl, None], c[sl, None], lam, n, band) @ _RGB_WEIGHTS
    return out.reshape(shape + (3,))


# ------------------------------------------------------------------------ tables for the shader

class FilmColorTable(NamedTuple):
    """``rgb[i, j]`` is :func:`film_color` at thickness ``t_i = i * t_max_nm / (n_thickness - 1)``
    and ``|cos theta| = c_j = (j / (n_cos - 1))^2``; C-contiguous float64 (n_thickness, n_cos, 3).

    The cosine axis is quadratic (uniform in ``sqrt(|cos theta|)``) because the film's colour
    changes fastest near grazing incidence, where the faces' reflectance runs to 1."""

    rgb: np.ndarray
    t_max_nm: float
    ior: float


def film_color_table(n_thickness=2048, n_cos=128, t_max_nm=2000.0, ior=1.33) -> FilmColorTable:
    """The film's colour (:func:`film_color`, band-averaged) on a (thickness x |cos theta|) grid
    for bilinear look-up (:func:`film_color_lookup`, :func:`lookup_rgb`); see
    :class:`FilmColorTable` for the grid.

    With the defaults (about 1 nm steps to 2 um, 128 cosines; 6.3 MB, about 1.3 s to build on
    one core) bilinear look-up is within 1e-3 of :func:`film_color` (max over the channels;
    measured 5e-4) everywhere except the grazing black-film corner, thickness < 20 nm together
    with ``|cos theta| < 0.1`` (beyond 84 degrees): there the colour jumps from black to the
    faces' near-mirror white within a thickness of about ``200 |cos theta|`` nm, and the error
    reaches 0.1 below 1 nm. Halving the samples in either direction doubles to quadruples the
    error.
    """
    if isinstance(n_thickness, bool) or not isinstance(n_thickness, (int, np.integer)) or n_thickness < 2:
        raise ValueError(f"n_thickness: must be an integer >= 2, got {n_thickness!r}")
    if isinstance(n_cos, bool) or not isinstance(n_cos, (int, np.integer)) or n_cos < 2:
        raise ValueError(f"n_cos: must be an integer >= 2, got {n_cos!r}")
    if not (isinstance(t_max_nm, (int, float, np.floating, np.integer)) and not isinstance(t_max_nm, bool)
            and math.isfinite(t_max_nm) and t_max_nm > 0):
        raise ValueError(f"t_max_nm: must be a finite number > 0, got {t_max_nm!r}")
    t = np.linspace(0.0, float(t_max_nm), int(n_thickness))
    c = np.linspace(0.0, 1.0, int(n_cos)) ** 2
    rgb = film_color(t[:, None], c[None, :], ior)
    return FilmColorTable(np.ascontiguousarray(rgb), float(t_max_nm), float(ior))


@njit(cache=True)
def lookup_rgb(rgb, t_max_nm, t_nm, cos_theta):
    """Bilinear look-up in a :class:`FilmColorTable`'s ``rgb`` (float64 (n_t, n_c, 3)) at one
    shading point: thickness ``t_nm`` clamped to ``[0, t_max_nm]`` (NaN counts as 0), ``|cos_theta|``
    clamped to ``[0, 1]`` (NaN counts as 0), bilinear in ``(t, sqrt(|cos|))``. Returns the tuple
    ``(r, g, b)`` of floats. For numba code (the shader) and plain Python alike; compiled on the
    first call (about 0.5 s), then cached on disk."""
    nt = rgb.shape[0]
    nc = rgb.shape[1]
    t = float(t_nm)
    if not (t > 0.0):
        t = 0.0
    t = min(t, t_max_nm)
    c = abs(float(cos_theta))
    if not (c > 0.0):
        c = 0.0
    c = min(c, 1.0)
    x = t / t_max_nm * (nt - 1)
    y = math.sqrt(c) * (nc - 1)
    i = min(int(x), nt - 2)
    j = min(int(y), nc - 2)
    fx = x - i
    fy = y - j
    w00 = (1.0 - fx) * (1.0 - fy)
    w01 = (1.0 - fx) * fy
    w10 = fx * (1.0 - fy)
    w11 = fx * fy
    r = w00 * rgb[i, j, 0] + w01 * rgb[i, j + 1, 0] + w10 * rgb[i + 1, j, 0] + w11 * rgb[i + 1, j + 1, 0]
    g = w00 * rgb[i, j, 1] + w01 * rgb[i, j + 1, 1] + w10 * rgb[i + 1, j, 1] + w11 * rgb[i + 1, j + 1, 1]
    b = w00 * rgb[i, j, 2] + w01 * rgb[i, j + 1, 2] + w10 * rgb[i + 1, j, 2] + w11 * rgb[i + 1, j + 1, 2]
    return r, g, b


def film_color_lookup(table: FilmColorTable, t_nm, cos_theta) -> np.ndarray:
    """Bilinear look-up of :func:`film_color` in ``table`` (numpy, vectorised; broadcasting
    ``t_nm`` against ``cos_theta``), (..., 3). The same arithmetic as :func:`lookup_rgb`: the
    thickness is clamped to ``[0, t_max_nm]``, ``|cos_theta|`` to ``[0, 1]``, NaN counts as 0."""
    rgb = np.asarray(table.rgb)
    nt, nc = rgb.shape[0], rgb.shape[1]
    t = np.clip(np.nan_to_num(np.asarray(t_nm, dtype=np.float64), nan=0.0), 0.0, table.t_max_nm)
    c = np.clip(np.abs(np.nan_to_num(np.asarray(cos_theta, dtype=np.float64), nan=0.0)), 0.0, 1.0)
    t, c = np.broadcast_arrays(t, c)
    x = t / table.t_max_nm * (nt - 1)
    y = np.sqrt(c) * (nc - 1)
    i = np.minimum(x.astype(np.int64), nt - 2)
    j = np.minimum(y.astype(np.int64), nc - 2)
    fx = (x - i)[..., None]
    fy = (y - j)[..., None]
    return ((1.0 - fx) * (1.0 - fy) * rgb[i, j] + (1.0 - fx) * fy * rgb[i, j + 1]
            + fx * (1.0 - fy) * rgb[i + 1, j] + fx * fy * rgb[i + 1, j + 1])


# ------------------------------------------------------------------------------ film thickness

def film_thicknesses(spec: dict, positions, ids, up) -> np.ndarray:
    """Each bubble's film thickness in nm under the render section's ``film_thickness`` rule.

    Gravity drains a foam's films downward (§3.4), so films thin with height: a bubble at the
    relative height ``f`` in the foam along ``up`` (0 at the lowest centre, 1 at the highest; 0.5
    when all are level) has ``bottom_nm + (top_nm - bottom_nm) f``, times ``1 + jitter (2 u - 1)``
    with ``u`` in [0, 1) a hash of the bubble's stable id: bubbles of one height differ, as films
    of different age do, and a bubble keeps its thickness from frame to frame."""
    p = np.asarray(positions, float).reshape(-1, 3)
    if not len(p):
        return np.zeros(0)
    h = p @ np.asarray(up, float)
    span = float(h.max() - h.min())
    f = (h - h.min()) / span if span > 0 else np.full(len(h), 0.5)
    t = spec["bottom_nm"] + (spec["top_nm"] - spec["bottom_nm"]) * f
    z = np.asarray(ids, dtype=np.uint64) * np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(31))) * np.uint64(0xBF58476D1CE4E5B9)
    z ^= z >> np.uint64(29)
    u = (z >> np.uint64(11)).astype(np.float64) / float(2 ** 53)
    return np.maximum(t * (1.0 + spec["jitter"] * (2.0 * u - 1.0)), 0.0)


_TABLES: dict = {}


def shader_table(ior: float, t_max_nm: float) -> FilmColorTable:
    """The colour table the shader reads (1,024 thicknesses x 64 cosines, about 0.3 s to build),
    kept per (ior, t_max) for the process."""
    key = (float(ior), float(t_max_nm))
    if key not in _TABLES:
        if len(_TABLES) >= 8:
            _TABLES.clear()
        _TABLES[key] = film_color_table(1024, 64, t_max_nm, ior)
    return _TABLES[key]
