"""Exact references (raycast_core.reference) against brute force in float64.

The brute force here is written from design.md alone: cell-centred trilinear interpolation
at index-space point u uses u - 0.5 clamped per axis to [0, n - 1], densities mapped by the
volume's range and clipped to [0, 1], sampled at the midpoints of tiny equal segments.
"""

import math

import numpy as np
import pytest

import raycast_core as rc
from raycast_core import reference as ref

from brute_force import trilinear64_index

H = 1e-4  # brute-force step (world units)


# -- brute force ------------------------------------------------------------------------------
def trilinear64(volume, points):
    """Float64 densities at world points (N, 3), straight from design.md."""
    p = np.atleast_2d(np.asarray(points, np.float64))
    m = volume.world_to_index()
    return trilinear64_index(volume, p @ m[:3, :3].T + m[:3, 3])


def chord(volume, origin, direction):
    t_in, t_out, hit = rc.intersect_volume(volume, origin, direction)
    return float(t_in[0]), float(t_out[0]), bool(hit[0])


def brute_samples(volume, origin, direction, h=H):
    """Midpoints of equal segments of length about h: (t, densities, segment length)."""
    t_in, t_out, _ = chord(volume, origin, direction)
    n = max(1, int(math.ceil((t_out - t_in) / h)))
    step = (t_out - t_in) / n
    t = t_in + (np.arange(n) + 0.5) * step
    return t, trilinear64(volume, origin + t[:, None] * direction), step


def tf_rgba(tf, d):
    keys = np.array([r[0] for r in tf.rows])
    cols = np.array([r[1] for r in tf.rows])
    return np.stack([np.interp(d, keys, cols[:, c]) for c in range(4)], axis=1)


def brute_accumulate(volume, tf, origin, direction, settings, h=H):
    """Opacity-corrected front-to-back compositing in float64, the last segment cut where O
    reaches the cutoff (so the cutoff is second-order accurate too)."""
    t, d, step = brute_samples(volume, origin, direction, h)
    rgba = tf_rgba(tf, d)
    a = rgba[:, 3]
    with np.errstate(divide="ignore"):
        o = np.where(a >= 1, 1.0, -np.expm1(step / settings.reference_distance * np.log1p(-a)))
    T = np.concatenate([[1.0], np.cumprod(1.0 - o)])
    O = 1.0 - T[1:]
    reached = np.flatnonzero(O >= settings.opacity_cutoff)
    if not reached.size:
        return (T[:-1, None] * o[:, None] * rgba[:, :3]).sum(axis=0), O[-1]
    n = reached[0]
    C = (T[:n, None] * o[:n, None] * rgba[:n, :3]).sum(axis=0)
    if o[n] >= 1.0:
        return C + T[n] * rgba[n, :3], 1.0
    return C + (T[n] - (1.0 - settings.opacity_cutoff)) * rgba[n, :3], settings.opacity_cutoff


# -- random cases -----------------------------------------------------------------------------
def random_case(seed):
    """A small random volume (any dtype, shape 1-6 per axis, spacing, a placement) and a ray
    from outside aimed at a point inside its box."""
    rng = np.random.default_rng(seed)
    shape = tuple(int(n) for n in rng.integers(1, 7, 3))
    kind = seed % 3
    if kind == 0:
        data = rng.random(shape)
    elif kind == 1:
        data = rng.integers(0, 256, shape).astype(np.uint8)
    else:
        data = rng.integers(-1000, 3000, shape).astype(np.int16)
    matrix = np.eye(4)
    if seed % 2:
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        matrix[:3, :3] = q * rng.uniform(0.5, 2.0)
        matrix[:3, 3] = rng.normal(size=3) * 0.3
    vol = rc.Volume(data, spacing=rng.uniform(0.5, 2.0, 3), matrix=matrix)
    target = vol.half_extent * rng.uniform(-0.9, 0.9, 3)
    target = matrix[:3, :3] @ target + matrix[:3, 3]
    direction = rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    origin = target - 4.0 * direction
    return vol, origin, direction


SEEDS = range(12)


@pytest.fixture(params=SEEDS, ids=lambda s: f"seed{s}")
def case(request):
    return random_case(request.param)


# -- maximum ----------------------------------------------------------------------------------
def test_exact_maximum_is_at_least_every_sampled_density(case):
    vol, o, d = case
    _, dens, _ = brute_samples(vol, o, d)
    assert ref.exact_maximum(vol, o, d).density >= dens.max() - 1e-12


def test_exact_maximum_matches_brute_force(case):
    vol, o, d = case
    _, dens, _ = brute_samples(vol, o, d)
    # the sampled maximum is at most half a step (times the slope) below the exact one
    assert ref.exact_maximum(vol, o, d).density == pytest.approx(dens.max(), abs=2e-3)


def test_exact_maximum_is_reached_where_it_says(case):
    vol, o, d = case
    m = ref.exact_maximum(vol, o, d)
    t_in, t_out, _ = chord(vol, o, d)
    assert t_in <= m.t <= t_out
    assert trilinear64(vol, o + m.t * d)[0] == pytest.approx(m.density, abs=1e-9)


def test_exact_maximum_of_a_miss_is_none():
    vol = rc.Volume(np.ones((2, 2, 2)))
    assert ref.exact_maximum(vol, (0, 0, 5), (1, 0, 0)) is None


# -- average ----------------------------------------------------------------------------------
def test_exact_average_matches_brute_force(case):
    vol, o, d = case
    _, dens, _ = brute_samples(vol, o, d)   # equal segments: the midpoint rule, O(h^2)
    assert ref.exact_average(vol, o, d) == pytest.approx(dens.mean(), abs=1e-6)


def test_exact_average_of_a_linear_ramp_is_its_middle_value():
    # 2x1x1: density 0 on x in [-1, -0.5], linear to 1 at x = 0.5, then 1
    vol = rc.Volume(np.array([[[0.0]], [[1.0]]]))
    assert ref.exact_average(vol, (-2, 0, 0), (1, 0, 0)) == pytest.approx(0.5, abs=1e-14)
    # only the right half of the box: mean over [0, 1] = (0.5 * 0.75 + 0.5 * 1) = 0.875
    assert ref.exact_average(vol, (0, 0, 0), (1, 0, 0)) == pytest.approx(0.875, abs=1e-14)


def test_exact_average_clips_densities_outside_the_value_range():
    # value_range (0.25, 0.75) maps 0 and 1 beyond [0, 1]: densities clip, a kinked ramp
    data = np.array([[[0.0]], [[1.0]]])
    vol = rc.Volume(data, value_range=(0.25, 0.75))
    _, dens, _ = brute_samples(vol, np.array([-2.0, 0, 0]), np.array([1.0, 0, 0]))
    assert ref.exact_average(vol, (-2, 0, 0), (1, 0, 0)) == pytest.approx(dens.mean(), abs=1e-7)


# -- first ------------------------------------------------------------------------------------
@pytest.mark.parametrize("fraction", [0.3, 0.5, 0.8])
def test_exact_first_matches_the_first_brute_force_sample_at_or_above_the_value(case, fraction):
    vol, o, d = case
    t, dens, step = brute_samples(vol, o, d)
    Y = dens.min() + fraction * (dens.max() - dens.min())
    if dens.max() - dens.min() < 1e-3:
        pytest.skip("flat along this ray")
    exact = ref.exact_first(vol, o, d, Y)
    t_bf = t[np.argmax(dens >= Y)]
    assert exact is not None
    # the first sample at or above Y is within one step after the crossing
    assert t_bf - step - 1e-9 <= exact <= t_bf + 1e-9


@pytest.mark.parametrize("fraction", [0.3, 0.5, 0.8])
def test_exact_first_crossing_has_the_matching_density(case, fraction):
    vol, o, d = case
    _, dens, _ = brute_samples(vol, o, d, h=1e-3)
    Y = dens.min() + fraction * (dens.max() - dens.min())
    t = ref.exact_first(vol, o, d, Y)
    t_in, _, _ = chord(vol, o, d)
    at = trilinear64(vol, o + t * d)[0]
    if t <= t_in + 1e-12:
        assert at >= Y - 1e-12   # already at or above Y where the ray enters
    else:
        assert at == pytest.approx(Y, abs=1e-9)


def test_exact_first_is_none_above_the_maximum(case):
    vol, o, d = case
    m = ref.exact_maximum(vol, o, d).density
    if m >= 1.0:
        pytest.skip("the maximum is 1")
    assert ref.exact_first(vol, o, d, min(1.0, m + 1e-6)) is None


def test_exact_first_finds_a_shell_thinner_than_any_sample_distance():
    # one voxel of 0.6 in a 9^3 grid of zeros: the ray grazes it where the density peaks
    data = np.zeros((9, 9, 9))
    data[4, 4, 4] = 0.6
    vol = rc.Volume(data, value_range=(0, 1))
    # through the voxel centre: the peak 0.6 at x = 0; 0.59 is reached just before it
    t = ref.exact_first(vol, (-2, 0, 0), (1, 0, 0), 0.59)
    # along x the density is 0.6 (1 - |x| / (2/9)): 0.59 at x = -(2/9) / 60
    assert t == pytest.approx(2 - (2 / 9) / 60, abs=1e-12)


def test_first_hits_agrees_with_exact_first():
    vol, o, d = random_case(3)
    rng = np.random.default_rng(0)
    dirs = d + 0.1 * rng.normal(size=(20, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    t, found, pos = ref.first_hits(vol, np.tile(o, (20, 1)), dirs, 0.5)
    for i in range(20):
        one = ref.exact_first(vol, o, dirs[i], 0.5)
        assert found[i] == (one is not None)
        if one is not None:
            assert t[i] == pytest.approx(one, abs=1e-12)
            np.testing.assert_allclose(pos[i], o + one * dirs[i])


# -- accumulate -------------------------------------------------------------------------------
TF_SMOOTH = rc.TransferFunction([(0.0, (1, 0, 0, 0.0)), (0.3, (0, 1, 0, 0.2)),
                                 (0.6, (0, 0, 1, 0.9)), (1.0, (1, 1, 1, 0.5))])


def test_exact_accumulate_matches_brute_force(case):
    vol, o, d = case
    s = rc.Settings(opacity_cutoff=1.0)
    exact = ref.exact_accumulate(vol, TF_SMOOTH, o, d, s)
    C, O = brute_accumulate(vol, TF_SMOOTH, o, d, s)
    np.testing.assert_allclose(exact.color, C, atol=1e-6)
    assert exact.opacity == pytest.approx(O, abs=1e-6)
    assert exact.termination_t is None


@pytest.mark.parametrize("cutoff", [0.3, 0.6])
def test_exact_accumulate_stops_where_the_opacity_reaches_the_cutoff(cutoff):
    vol, o, d = random_case(4)
    s = rc.Settings(opacity_cutoff=cutoff, reference_distance=0.05)
    exact = ref.exact_accumulate(vol, TF_SMOOTH, o, d, s)
    C, O = brute_accumulate(vol, TF_SMOOTH, o, d, s)
    assert exact.termination_t is not None
    assert exact.opacity == pytest.approx(cutoff, abs=1e-12)
    np.testing.assert_allclose(exact.color, C, atol=1e-5)
    # the optical depth up to termination_t gives exactly the cutoff's opacity
    t_in, _, _ = chord(vol, o, d)
    part = _accumulate_between(vol, o, d, t_in, exact.termination_t, 0.05)
    assert part == pytest.approx(cutoff, abs=1e-6)


def _accumulate_between(vol, o, d, t0, t1, ref_dist, n=20000):
    t = t0 + (np.arange(n) + 0.5) * (t1 - t0) / n
    a = tf_rgba(TF_SMOOTH, trilinear64(vol, o + t[:, None] * d))[:, 3]
    tau = -np.log1p(-a).sum() * (t1 - t0) / n / ref_dist
    return -math.expm1(-tau)


def test_exact_accumulate_and_first_clip_densities_outside_the_value_range():
    vol, o, d = random_case(0)
    clipped = rc.Volume(vol.data, spacing=vol.spacing, matrix=vol.matrix, value_range=(0.3, 0.7))
    s = rc.Settings(opacity_cutoff=1.0)
    exact = ref.exact_accumulate(clipped, TF_SMOOTH, o, d, s)
    C, O = brute_accumulate(clipped, TF_SMOOTH, o, d, s)
    np.testing.assert_allclose(exact.color, C, atol=1e-6)
    t, dens, step = brute_samples(clipped, o, d)
    first = ref.exact_first(clipped, o, d, 0.9)
    assert dens.max() == 1.0 and ref.exact_maximum(clipped, o, d).density == 1.0
    assert t[np.argmax(dens >= 0.9)] - step <= first <= t[np.argmax(dens >= 0.9)] + 1e-9


def test_exact_accumulate_of_a_constant_medium_is_analytic():
    vol = rc.Volume(np.full((3, 3, 3), 0.5), value_range=(0, 1))
    tf = rc.TransferFunction([(0.0, (0.2, 0.6, 1.0, 0.1))])
    r = ref.exact_accumulate(vol, tf, (-3, 0, 0), (1, 0, 0), rc.Settings(opacity_cutoff=1.0))
    o = 1 - 0.9 ** 20
    np.testing.assert_allclose(r.color, [0.2 * o, 0.6 * o, o], atol=1e-12)
    assert r.opacity == pytest.approx(o, abs=1e-12)


def test_alpha_one_makes_the_ray_opaque_where_it_starts():
    # density ramps 0 -> 1 along x; alpha is 1 from density 0.5 up: opaque at x = 0
    vol = rc.Volume(np.array([[[0.0]], [[1.0]]]))
    tf = rc.TransferFunction([(0.0, (1, 0, 0, 0.0)), (0.5, (0, 1, 0, 1.0)), (1.0, (0, 0, 1, 1.0))])
    s = rc.Settings(opacity_cutoff=1.0)
    r = ref.exact_accumulate(vol, tf, (-2, 0, 0), (1, 0, 0), s)
    C, O = brute_accumulate(vol, tf, np.array([-2.0, 0, 0]), np.array([1.0, 0, 0]), s)
    assert r.opacity == 1.0
    assert r.termination_t == pytest.approx(2.0, abs=1e-9)
    assert np.all(np.isfinite(r.color))
    np.testing.assert_allclose(r.color, C, atol=2e-3)   # the brute force is first order here


def test_alpha_one_at_a_single_density_is_not_opaque():
    # alpha peaks at 1 only at density 0.5: -ln(1 - a) is integrable, the ray goes through
    vol = rc.Volume(np.array([[[0.0]], [[1.0]]]))
    tf = rc.TransferFunction([(0.0, (1, 1, 1, 0.0)), (0.5, (1, 1, 1, 1.0)), (1.0, (1, 1, 1, 0.0))])
    s = rc.Settings(opacity_cutoff=1.0)
    r = ref.exact_accumulate(vol, tf, (-2, 0, 0), (1, 0, 0), s)
    C, O = brute_accumulate(vol, tf, np.array([-2.0, 0, 0]), np.array([1.0, 0, 0]), s, h=1e-5)
    assert r.opacity < 1.0
    assert r.opacity == pytest.approx(O, abs=1e-4)


def _smooth_scene():
    n = 24
    c = (np.arange(n) + 0.5) / n * 2 - 1
    x, y, z = np.meshgrid(c, c, c, indexing="ij")
    data = np.exp(-((x - 0.1) ** 2 + y ** 2 + (z + 0.1) ** 2) / 0.15).astype(np.float32)
    vol = rc.Volume(data, value_range=(0.0, 1.0))
    tf = rc.TransferFunction([(0.0, (1, 0.5, 0, 0.0)), (0.5, (0.2, 0.8, 0.2, 0.4)),
                              (1.0, (0.2, 0.2, 1.0, 0.9))])
    cam = rc.Camera.look_at((0.8, -3.6, 1.2), (0, 0, 0), fov=40, width=10, height=10)
    return vol, tf, cam


def test_core_accumulate_converges_to_the_reference():
    # no cutoff: the error is second order and shrinks at every halving
    vol, tf, cam = _smooth_scene()
    s = rc.Settings(method="accumulate", background=(0.1, 0.2, 0.3), opacity_cutoff=1.0)
    exact = ref.reference_render(vol, tf, cam, s)
    assert exact[..., 3].max() > 0.999   # a demanding, nearly opaque volume
    errors = [np.abs(rc.render(vol, tf, cam, s.replace(sample_distance=sd)) - exact).max()
              for sd in (0.08, 0.04, 0.02, 0.01, 0.005)]
    assert all(b < a for a, b in zip(errors, errors[1:])), errors
    assert errors[-1] < 1e-4, errors


def test_core_accumulate_with_the_cutoff_converges_to_the_reference():
    # the sample that reaches the cutoff is included: a first-order overshoot, not monotone
    vol, tf, cam = _smooth_scene()
    s = rc.Settings(method="accumulate", opacity_cutoff=0.99)
    exact = ref.reference_render(vol, tf, cam, s)
    assert exact[..., 3].max() == pytest.approx(0.99)
    errors = [np.abs(rc.render(vol, tf, cam, s.replace(sample_distance=sd)) - exact).max()
              for sd in (0.08, 0.005)]
    assert errors[1] < 1e-3 and errors[1] < errors[0] / 5, errors


def test_core_cast_ray_converges_to_exact_accumulate():
    vol, tf, cam = _smooth_scene()
    o, d = cam.ray(5, 5)
    s = rc.Settings(opacity_cutoff=1.0)
    e = ref.exact_accumulate(vol, tf, o, d, s)
    exact = np.r_[e.color, e.opacity]
    errors = [np.abs(rc.cast_ray(vol, tf, o, d, s.replace(sample_distance=sd)).color - exact).max()
              for sd in (0.08, 0.04, 0.02, 0.01)]
    assert all(b < a for a, b in zip(errors, errors[1:])), errors
    assert errors[-1] < 1e-3


@pytest.mark.parametrize("method", ["average", "maximum", "first"])
def test_core_converges_to_the_reference_for_the_other_methods(method):
    vol, tf, cam = _smooth_scene()
    s = rc.Settings(method=method, density_matching_value=0.4)
    exact = ref.reference_render(vol, tf, cam, s)
    coarse = np.abs(rc.render(vol, tf, cam, s.replace(sample_distance=0.1)) - exact).max()
    fine = np.abs(rc.render(vol, tf, cam, s.replace(sample_distance=0.0025)) - exact).max()
    assert fine < 2e-3
    assert fine <= coarse


# -- hard rays --------------------------------------------------------------------------------
HARD_RAYS = {
    "along x": ((-3, 0.1, -0.2), (1, 0, 0)),
    "along y": ((0.3, -3, 0.05), (0, 1, 0)),
    "along z through voxel centres": ((0.25, 0.25, -3), (0, 0, 1)),
    "in the face x = 1": ((1, -3, 0.2), (0, 1, 0)),
    "in the face z = -1, diagonal": ((-3, -3, -1), (1, 1, 0)),
    "along an edge": ((-1, -1, -3), (0, 0, 1)),
    "through a corner": ((-2, -2, -2), (1, 1, 1)),
    "from inside": ((0.1, 0.2, 0.3), (0.3, -0.2, 1)),
}


@pytest.mark.parametrize("name", list(HARD_RAYS))
def test_hard_rays_give_finite_answers_that_match_brute_force(name):
    o, d = (np.asarray(v, np.float64) for v in HARD_RAYS[name])
    d = d / np.linalg.norm(d)
    rng = np.random.default_rng(7)
    vol = rc.Volume(rng.random((4, 4, 4)), value_range=(0, 1))   # voxel centres at +-0.25, +-0.75
    s = rc.Settings(opacity_cutoff=1.0)
    _, dens, _ = brute_samples(vol, o, d)
    m = ref.exact_maximum(vol, o, d)
    assert np.isfinite(m.density) and np.isfinite(m.t)
    assert m.density == pytest.approx(dens.max(), abs=2e-3)
    assert ref.exact_average(vol, o, d) == pytest.approx(dens.mean(), abs=1e-6)
    a = ref.exact_accumulate(vol, TF_SMOOTH, o, d, s)
    C, O = brute_accumulate(vol, TF_SMOOTH, o, d, s)
    assert np.all(np.isfinite(a.color)) and math.isfinite(a.opacity)
    np.testing.assert_allclose(a.color, C, atol=1e-6)
    t = ref.exact_first(vol, o, d, 0.5 * (dens.min() + dens.max()))
    assert t is not None and math.isfinite(t)


@pytest.mark.parametrize("shape", [(1, 1, 1), (1, 5, 5), (2, 2, 2)])
def test_degenerate_volumes_match_brute_force(shape):
    vol = rc.Volume(np.random.default_rng(1).random(shape), value_range=(0, 1))
    o, d = np.array([-3.0, -0.4, 0.3]), np.array([1.0, 0.2, -0.1])
    d /= np.linalg.norm(d)
    _, dens, _ = brute_samples(vol, o, d)
    assert ref.exact_average(vol, o, d) == pytest.approx(dens.mean(), abs=1e-6)
    assert ref.exact_maximum(vol, o, d).density == pytest.approx(dens.max(), abs=2e-3)
    s = rc.Settings(opacity_cutoff=1.0)
    np.testing.assert_allclose(ref.exact_accumulate(vol, TF_SMOOTH, o, d, s).color,
                               brute_accumulate(vol, TF_SMOOTH, o, d, s)[0], atol=1e-6)


def test_a_far_camera_gives_the_answers_of_a_near_one():
    vol, o, d = random_case(5)
    far = o - 1e4 * d
    Y = 0.9 * ref.exact_maximum(vol, o, d).density
    assert ref.exact_first(vol, far, d, Y) == pytest.approx(
        1e4 + ref.exact_first(vol, o, d, Y), abs=1e-8)
    assert ref.exact_average(vol, far, d) == pytest.approx(ref.exact_average(vol, o, d), abs=1e-9)
    s = rc.Settings()
    np.testing.assert_allclose(ref.exact_accumulate(vol, TF_SMOOTH, far, d, s).color,
                               ref.exact_accumulate(vol, TF_SMOOTH, o, d, s).color, atol=1e-7)


def test_a_ray_touching_only_an_edge_misses():
    vol = rc.Volume(np.ones((2, 2, 2)))
    o, d = np.array([-3.0, 1.0, 0.0]), np.array([1.0, -1.0, 0.0]) / math.sqrt(2)
    assert ref.exact_average(vol, o, d) is None
    assert ref.exact_first(vol, o, d, 0.5) is None
    np.testing.assert_array_equal(ref.reference_rays(vol, TF_SMOOTH, o, d), [[0, 0, 0, 0]])


# -- images -----------------------------------------------------------------------------------
def test_reference_render_uses_the_core_pixel_convention():
    vol, tf, cam = _smooth_scene()
    s = rc.Settings(background=(0.2, 0.4, 0.6), supersampling=2)
    img = ref.reference_render(vol, tf, cam, s)
    assert img.shape == (10, 10, 4) and img.dtype == np.float64
    o, d = cam.subpixel_rays(3, 4, 2)
    sub = ref.reference_rays(vol, tf, o, d, s)
    np.testing.assert_allclose(img[3, 4], sub.mean(axis=0))
    e = ref.exact_accumulate(vol, tf, o[0], d[0], s)
    np.testing.assert_allclose(sub[0], np.r_[e.color + (1 - e.opacity) * np.array(s.background),
                                             e.opacity])
    # a pixel whose rays miss the box is the background
    far = rc.Camera.look_at((0.8, -3.6, 1.2), (0, 0, 0), fov=170, width=9, height=9)
    corner = ref.reference_render(vol, tf, far, s)[0, 0]
    np.testing.assert_allclose(corner, [0.2, 0.4, 0.6, 0.0])


@pytest.mark.parametrize("method", list(rc.METHODS))
def test_reference_render_has_no_nan(method):
    vol, tf, cam = _smooth_scene()
    img = ref.reference_render(vol, tf, cam, rc.Settings(method=method))
    assert np.all(np.isfinite(img))
    assert img.min() >= 0.0 and img.max() <= 1.0 + 1e-12
