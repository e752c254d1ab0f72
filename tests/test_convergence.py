"""Convergence of accumulate with opacity correction (design.md, "Transfer function").

With a' = 1 - (1 - a)^(L / reference_distance) every segment's transmittance is
(1 - a)^(L / ref), so on a constant medium the opacity of a chord of length D is exactly
1 - (1 - a)^(D / ref) whatever the sample distance; on a smooth volume the image converges as
the sample distance shrinks.
"""

import math

import numpy as np
import pytest

import raycast_core as rc

COLOUR = (0.2, 0.6, 1.0)
CONST_TF = rc.TransferFunction([(0.0, COLOUR + (0.1,))])  # one row: everywhere a = 0.1


def constant_volume():
    return rc.Volume(np.full((3, 3, 3), 0.5, np.float32), value_range=(0.0, 1.0))


def ray(origin, direction, **settings):
    d = np.asarray(direction, float)
    return rc.cast_ray(constant_volume(), CONST_TF, np.asarray(origin, float),
                       d / np.linalg.norm(d), rc.Settings(opacity_cutoff=1.0, **settings))


@pytest.mark.parametrize("sd", [0.3, 0.1, 0.07, 0.013])
def test_constant_medium_opacity_is_independent_of_the_sample_distance(sd):
    # chord 2 along x: O = 1 - 0.9^(2 / 0.1) = 1 - 0.9^20 = 0.878423...
    r = ray((-3, 0, 0), (1, 0, 0), sample_distance=sd)
    o = 1 - 0.9 ** 20
    np.testing.assert_allclose(r.color, [o * COLOUR[0], o * COLOUR[1], o * COLOUR[2], o],
                               atol=2e-6)


@pytest.mark.parametrize("sd", [0.25, 0.04])
def test_constant_medium_along_the_diagonal(sd):
    # chord 2 sqrt3 along the main diagonal: O = 1 - 0.9^(20 sqrt3)
    r = ray((-2, -2, -2), (1, 1, 1), sample_distance=sd)
    assert float(r.color[3]) == pytest.approx(1 - 0.9 ** (20 * math.sqrt(3)), abs=2e-6)


def test_constant_medium_with_another_reference_distance():
    # ref 0.25: O = 1 - 0.9^(2 / 0.25) = 1 - 0.9^8
    r = ray((-3, 0, 0), (1, 0, 0), sample_distance=0.15, reference_distance=0.25)
    assert float(r.color[3]) == pytest.approx(1 - 0.9 ** 8, abs=2e-6)


def test_without_correction_each_sample_adds_the_table_alpha():
    # sd 0.3 over a chord of 2: 7 samples (6 x 0.3 + 0.2), each o = 0.1: O = 1 - 0.9^7
    r = ray((-3, 0, 0), (1, 0, 0), sample_distance=0.3, opacity_correction=False)
    assert len(r.t) == 7
    assert float(r.color[3]) == pytest.approx(1 - 0.9 ** 7, abs=2e-6)


# -- a smooth volume -----------------------------------------------------------------------------

def smooth_volume(n=20):
    x, y, z = np.meshgrid(*[np.linspace(-1, 1, n)] * 3, indexing="ij")
    r2 = (x - 0.15) ** 2 + (y + 0.1) ** 2 + z ** 2
    data = 0.8 * np.exp(-r2 / 0.35) + 0.15 * np.sin(2.0 * x) * np.cos(1.5 * z) + 0.15
    return rc.Volume(np.clip(data, 0, 1).astype(np.float32), value_range=(0.0, 1.0))


SMOOTH_TF = rc.TransferFunction([(0.0, (0.0, 0.0, 0.0, 0.0)), (0.4, (0.9, 0.3, 0.1, 0.08)),
                                 (1.0, (1.0, 0.9, 0.7, 0.35))])


def image(vol, sd, cam):
    s = rc.Settings(method="accumulate", sample_distance=sd, opacity_correction=True,
                    opacity_cutoff=1.0)
    return rc.render(vol, SMOOTH_TF, cam, s).astype(np.float64)


def test_accumulate_converges_as_the_sample_distance_halves():
    vol = smooth_volume()
    cam = rc.Camera.look_at((0.3, -3.2, 0.6), (0, 0, 0), fov=45.0, width=12, height=12)
    reference = image(vol, 0.2 / 128, cam)
    errors = [float(np.abs(image(vol, sd, cam) - reference).mean())
              for sd in (0.2, 0.1, 0.05, 0.025, 0.0125)]
    assert all(b < a for a, b in zip(errors, errors[1:])), errors
    assert errors[-1] < 0.25 * errors[0], errors
    assert errors[-1] < 2e-3, errors


def test_without_opacity_correction_the_opacity_grows_as_the_sample_distance_halves():
    # the contrast that makes the correction necessary: more samples, more opaque
    vol = smooth_volume()
    cam = rc.Camera.look_at((0.3, -3.2, 0.6), (0, 0, 0), fov=45.0, width=6, height=6)
    alphas = []
    for sd in (0.2, 0.1, 0.05):
        s = rc.Settings(sample_distance=sd, opacity_correction=False, opacity_cutoff=1.0)
        alphas.append(float(rc.render(vol, SMOOTH_TF, cam, s)[..., 3].mean()))
    assert alphas[0] < alphas[1] < alphas[2]


def test_constant_medium_seen_from_far_away():
    # the chord is still 2 long: O = 1 - 0.9^20, whatever the distance to the volume
    r = ray((-1000.0, 0.0, 0.0), (1, 0, 0), sample_distance=0.05)
    assert r.t_in == pytest.approx(999.0)
    assert len(r.t) == 40
    assert float(r.color[3]) == pytest.approx(1 - 0.9 ** 20, abs=2e-6)
    np.testing.assert_allclose(r.positions[[0, -1], 0], [-0.975, 0.975], atol=1e-5)
