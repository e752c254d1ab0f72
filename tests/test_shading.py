"""Specification tests for first's shading: C = f(Y).rgb f(Y).a (k_a + (1 - k_a) |N . L|),
N the density gradient's direction at the hit, L back along the ray.

The test volume is a ball whose density falls linearly with the radius, d = 1 - r, so the
iso-surface d = 0.5 is the sphere r = 0.5 and its normal at a hit p is p / |p|: an
independent formula for |N . L|.
"""

import numpy as np
import pytest

import raycast_core as rc

_N = 48


@pytest.fixture(scope="module")
def ball():
    x = (np.arange(_N) + 0.5) / _N * 2 - 1
    X, Y, Z = np.meshgrid(x, x, x, indexing="ij")
    return rc.Volume(np.clip(1 - np.sqrt(X ** 2 + Y ** 2 + Z ** 2), 0, 1).astype(np.float32),
                     value_range=(0, 1))


# clear below the surface, opaque white from it on
TF = rc.TransferFunction([(0.0, (0, 0, 0, 0)), (0.5, (0, 0, 0, 0)), (0.5, (1, 1, 1, 1)),
                          (1.0, (1, 1, 1, 1))])
CAM = rc.Camera.look_at((0, -4, 0), (0, 0, 0), fov=30.0, width=32, height=32)


def _settings(**kw):
    base = dict(method="first", sample_distance=0.01, density_matching_value=0.5,
                shading=True, ambient=0.0, hit_refinement="bisect")
    return rc.Settings(**{**base, **kw})


@pytest.mark.parametrize("col", [16, 19, 21, 22])
def test_shading_is_the_cosine_between_the_surface_normal_and_the_ray(ball, col):
    ray = rc.cast_pixel(ball, TF, CAM, 16, col, _settings())[0]
    p = ray.hit_position
    want = abs(p / np.linalg.norm(p) @ ray.direction)
    assert ray.shade == pytest.approx(want, abs=2e-3)
    np.testing.assert_allclose(ray.color[:3], want, atol=2e-3)     # f(Y) = white, a = 1
    assert ray.color[3] == 1.0                                     # O stays f(Y).a


def test_ambient_is_the_floor_of_the_shading(ball):
    flat = rc.cast_pixel(ball, TF, CAM, 16, 23, _settings(ambient=0.0))[0].shade
    lit = rc.cast_pixel(ball, TF, CAM, 16, 23, _settings(ambient=0.4))[0].shade
    assert lit == pytest.approx(0.4 + 0.6 * flat, abs=1e-6)


def test_ambient_one_gives_the_unshaded_image(ball):
    plain = rc.render(ball, TF, CAM, _settings(shading=False))
    np.testing.assert_array_equal(rc.render(ball, TF, CAM, _settings(ambient=1.0)), plain)


def test_shading_scales_the_composited_colour_from_the_hit_on(ball):
    ray = rc.cast_pixel(ball, TF, CAM, 16, 21, _settings())[0]
    ti = ray.termination_index
    np.testing.assert_allclose(ray.composited_colors[ti:], ray.shade, atol=1e-6)
    assert (ray.composited_colors[:ti] == 0).all()
    assert "shading: C = f(Y).rgb f(Y).a (k_a + (1 - k_a) |N . L|)" in ray.formulas()


def test_render_and_cast_ray_agree_with_shading(ball):
    s = _settings(ambient=0.2)
    img = rc.render(ball, TF, CAM, s)
    for row, col in ((16, 16), (10, 20), (20, 12), (3, 3)):
        np.testing.assert_allclose(img[row, col], rc.cast_pixel(ball, TF, CAM, row, col, s)[0]
                                   .color, atol=1e-6)


def test_shading_changes_only_first(ball):
    for method in ("accumulate", "average", "maximum"):
        s = _settings(method=method)
        np.testing.assert_array_equal(rc.render(ball, TF, CAM, s),
                                      rc.render(ball, TF, CAM, s.replace(shading=False)))


def test_a_hit_where_the_gradient_is_zero_is_lit_fully():
    vol = rc.Volume(np.full((4, 4, 4), 200, np.uint8))           # constant: no gradient
    tf = rc.TransferFunction([(0.0, (1, 1, 1, 1)), (1.0, (1, 1, 1, 1))])
    ray = rc.cast_ray(vol, tf, (0, 0, 5), (0, 0, -1), _settings(density_matching_value=0.5))
    assert ray.shade == 1.0 and np.isfinite(ray.color).all()


def test_shading_renders_on_the_numpy_path(ball):
    assert rc.engine_used(ball, _settings()) == "numpy"
    with pytest.raises(ValueError, match="first's shading renders on the NumPy path only"):
        rc.render(ball, TF, CAM, _settings(), engine="numba")


@pytest.mark.parametrize("bad", [-0.1, 1.5, float("nan")])
def test_ambient_outside_zero_to_one_is_refused(bad):
    with pytest.raises(ValueError, match="ambient must be"):
        rc.Settings(ambient=bad)
