"""Specification tests for `cast_ray`, `cast_pixel`, the RayRecord and `render`.

design.md: the pixel is C + (1 - O) * background with alpha O; supersampling averages the
colours of an s x s grid of sub-pixel rays; `render` and `cast_ray` agree pixel by pixel (1e-5).
"""

import numpy as np
import pytest

import raycast_core as rc

METHODS = ("accumulate", "average", "maximum", "first")
# f(d) = (d, d/2, 1 - d, d)
RAMP = rc.TransferFunction([(0.0, (0.0, 0.0, 1.0, 0.0)), (1.0, (1.0, 0.5, 0.0, 1.0))])
# a table with a peak, clear at 0 (for images with structure)
PEAK = rc.TransferFunction([(0.0, (0, 0, 0, 0)), (0.3, (0.2, 0.4, 1.0, 0.1)),
                            (0.6, (1.0, 0.8, 0.2, 0.6)), (1.0, (1.0, 1.0, 1.0, 0.9))])


def constant_volume(value=0.5, shape=(2, 2, 2)):
    return rc.Volume(np.full(shape, value, dtype=np.float32), value_range=(0.0, 1.0))


def blob_volume(n=12):
    # a smooth, off-centre blob with a ring, in [0, 1]
    x, y, z = np.meshgrid(*[np.linspace(-1, 1, n)] * 3, indexing="ij")
    r = np.sqrt((x - 0.2) ** 2 + y ** 2 + (z + 0.1) ** 2)
    data = 0.9 * np.exp(-(r / 0.45) ** 2) + 0.6 * np.exp(-((r - 0.75) / 0.12) ** 2)
    return rc.Volume(np.clip(data, 0, 1).astype(np.float32), value_range=(0.0, 1.0))


# The hand ray: constant density 0.5 in the cube [-1, 1]^3 (2x2x2 voxels), from (-3, 0, 0)
# along +x: chord t in [2, 4]; sample_distance 0.5 -> t = 2.25, 2.75, 3.25, 3.75,
# x = -0.75, -0.25, 0.25, 0.75, each for 0.5. RAMP: c = (0.5, 0.25, 0.5), a = 0.5; with
# reference_distance 0.5 the correction is the identity, o = 0.5.
# O_n = 1 - 0.5^n = 0.5, 0.75, 0.875, 0.9375 and C_n = O_n c.
HAND = dict(sample_distance=0.5, reference_distance=0.5)
O_HAND = np.array([0.5, 0.75, 0.875, 0.9375])
C_HAND = O_HAND[:, None] * np.array([0.5, 0.25, 0.5])


def hand_ray(**settings):
    s = rc.Settings(**{**HAND, **settings})
    return rc.cast_ray(constant_volume(), RAMP, np.array([-3.0, 0.0, 0.0]),
                       np.array([1.0, 0.0, 0.0]), s)


# -- cast_ray ------------------------------------------------------------------------------

def test_cast_ray_chord_and_samples_by_hand():
    r = hand_ray()
    assert r.hit
    assert r.t_in == pytest.approx(2.0)
    assert r.t_out == pytest.approx(4.0)
    np.testing.assert_allclose(r.t, [2.25, 2.75, 3.25, 3.75], atol=1e-9)
    np.testing.assert_allclose(r.segment_lengths, [0.5] * 4, atol=1e-9)
    np.testing.assert_allclose(r.positions, [[-0.75, 0, 0], [-0.25, 0, 0], [0.25, 0, 0],
                                             [0.75, 0, 0]], atol=1e-9)
    np.testing.assert_allclose(r.densities, [0.5] * 4, atol=1e-6)


def test_cast_ray_compositing_by_hand():
    r = hand_ray()
    np.testing.assert_allclose(r.colors, [[0.5, 0.25, 0.5, 0.5]] * 4, atol=1e-6)
    np.testing.assert_allclose(r.opacities, [0.5] * 4, atol=1e-6)
    np.testing.assert_allclose(r.composited_opacities, O_HAND, atol=1e-6)
    np.testing.assert_allclose(r.composited_colors, C_HAND, atol=1e-6)
    assert r.termination_index is None
    np.testing.assert_allclose(r.color, [0.46875, 0.234375, 0.46875, 0.9375], atol=1e-6)


def test_cast_ray_pixel_colour_adds_the_background_behind():
    # rgb = C + (1 - O) bg = 0.9375 (0.5, 0.25, 0.5) + 0.0625 (0.2, 0.4, 0.6)
    r = hand_ray(background=(0.2, 0.4, 0.6))
    np.testing.assert_allclose(r.color, [0.48125, 0.259375, 0.50625, 0.9375], atol=1e-6)


def test_cast_ray_with_opacity_correction_uses_world_segment_lengths():
    # reference 0.1: o = 1 - 0.5^(0.5 / 0.1) = 0.96875 per sample
    r = hand_ray(reference_distance=0.1)
    np.testing.assert_allclose(r.opacities, [0.96875] * 4, atol=1e-6)
    assert r.composited_opacities[1] == pytest.approx(1 - 0.03125 ** 2, abs=1e-6)


def test_cast_ray_terminates_at_the_cutoff_sample_with_ert():
    r = hand_ray(opacity_cutoff=0.875, early_ray_termination=True)
    assert r.termination_index == 2
    assert len(r.t) == len(r.densities) == len(r.positions) == 3
    assert len(r.composited_opacities) == 3
    np.testing.assert_allclose(r.color, [0.4375, 0.21875, 0.4375, 0.875], atol=1e-6)


def test_cast_ray_keeps_sampling_after_termination_without_ert():
    r = hand_ray(opacity_cutoff=0.875, early_ray_termination=False)
    assert r.termination_index == 2
    assert len(r.t) == 4
    np.testing.assert_allclose(r.composited_opacities, [0.5, 0.75, 0.875, 0.875], atol=1e-6)
    np.testing.assert_allclose(r.color, [0.4375, 0.21875, 0.4375, 0.875], atol=1e-6)


def test_cast_ray_that_misses_has_no_samples_and_shows_the_background():
    s = rc.Settings(background=(0.2, 0.4, 0.6))
    r = rc.cast_ray(constant_volume(), RAMP, np.array([-3.0, 5.0, 0.0]),
                    np.array([1.0, 0.0, 0.0]), s)
    assert not r.hit
    assert len(r.t) == len(r.densities) == len(r.composited_opacities) == 0
    assert r.termination_index is None
    np.testing.assert_allclose(r.color, [0.2, 0.4, 0.6, 0.0], atol=1e-7)


def test_cast_ray_positions_are_origin_plus_t_direction_and_densities_are_sampled():
    vol = blob_volume()
    origin = np.array([0.3, -3.0, 0.4])
    direction = np.array([-0.1, 1.0, -0.2])
    direction /= np.linalg.norm(direction)
    r = rc.cast_ray(vol, PEAK, origin, direction, rc.Settings(sample_distance=0.07))
    assert r.hit
    np.testing.assert_allclose(r.positions, origin + np.asarray(r.t)[:, None] * direction,
                               atol=1e-9)
    np.testing.assert_allclose(r.densities, rc.sample(vol, np.asarray(r.positions)), atol=1e-6)
    np.testing.assert_allclose(np.sum(r.segment_lengths), r.t_out - r.t_in, atol=1e-9)
    # the record's arrays may be float32: the spacing is the sample distance to 1e-6
    np.testing.assert_allclose(np.diff(np.asarray(r.t, np.float64))[:-1], 0.07, atol=1e-6)


def test_cast_ray_origin_inside_the_volume_starts_at_the_origin():
    r = rc.cast_ray(constant_volume(), RAMP, np.array([0.0, 0.0, 0.0]),
                    np.array([0.0, 0.0, 1.0]), rc.Settings(**HAND))
    assert r.t_in == 0.0
    assert r.t_out == pytest.approx(1.0)
    np.testing.assert_allclose(r.t, [0.25, 0.75], atol=1e-9)


# -- the breakdown table and formulas ---------------------------------------------------------

def test_table_has_one_row_per_sample_and_a_termination_row_after_the_terminating_sample():
    rows = hand_ray(opacity_cutoff=0.875).table()
    assert len(rows) == 5
    assert [row["n"] for row in rows] == [1, 2, 3, None, 4]
    assert rows[3]["label"] == "Ray Termination"


def test_table_rows_hold_the_sample_values():
    rows = hand_ray().table()
    assert [row["n"] for row in rows] == [1, 2, 3, 4]
    first = rows[0]
    assert first["density"] == pytest.approx(0.5, abs=1e-6)
    np.testing.assert_allclose(first["color"], [0.5, 0.25, 0.5, 0.5], atol=1e-6)
    np.testing.assert_allclose(first["composited_color"], [0.25, 0.125, 0.25], atol=1e-6)
    assert rows[2]["composited_opacity"] == pytest.approx(0.875, abs=1e-6)


def test_table_text_rounds_to_the_given_decimals_and_shows_the_termination():
    rec = hand_ray(opacity_cutoff=0.875)
    text3 = rec.table_text(decimals=3)
    assert "Ray Termination" in text3
    assert "0.875" in text3
    text2 = rec.table_text(decimals=2)
    assert "0.88" in text2
    assert "0.875" not in text2


@pytest.mark.parametrize("method", METHODS)
def test_formulas_are_text_naming_the_composited_colour_and_opacity(method):
    rec = rc.cast_ray(constant_volume(), RAMP, np.array([-3.0, 0, 0]), np.array([1.0, 0, 0]),
                      rc.Settings(method=method))
    text = rec.formulas()
    assert isinstance(text, str) and text.strip()
    assert "C" in text and "O" in text
    if method in ("accumulate", "first"):
        assert "T" in text


def test_formulas_differ_between_methods():
    texts = set()
    for method in METHODS:
        rec = rc.cast_ray(constant_volume(), RAMP, np.array([-3.0, 0, 0]),
                          np.array([1.0, 0, 0]), rc.Settings(method=method))
        texts.add(rec.formulas())
    assert len(texts) == 4


# -- cast_pixel -----------------------------------------------------------------------------

def test_cast_pixel_without_supersampling_is_the_primary_ray():
    vol = blob_volume()
    cam = rc.Camera.look_at((0, -3.5, 0.4), (0, 0, 0), width=5, height=5)
    s = rc.Settings(sample_distance=0.05)
    records = rc.cast_pixel(vol, PEAK, cam, 2, 1, s)
    assert len(records) == 1
    origin, direction = cam.ray(2, 1)
    direct = rc.cast_ray(vol, PEAK, origin, direction, s)
    np.testing.assert_allclose(records[0].color, direct.color, atol=1e-7)
    np.testing.assert_allclose(records[0].direction, direction, atol=1e-12)


def test_cast_pixel_with_supersampling_gives_s_squared_rays():
    vol = blob_volume()
    cam = rc.Camera.look_at((0, -3.5, 0.4), (0, 0, 0), width=5, height=5)
    records = rc.cast_pixel(vol, PEAK, cam, 2, 1, rc.Settings(supersampling=3))
    assert len(records) == 9
    _, dirs = cam.pixel_rays(supersampling=3)
    got = sorted(tuple(np.round(r.direction, 9)) for r in records)
    want = sorted(tuple(np.round(d, 9)) for d in dirs[2, 1])
    np.testing.assert_allclose(got, want, atol=1e-9)


# -- render -----------------------------------------------------------------------------------

def test_render_returns_float32_rgba_of_the_camera_size():
    cam = rc.Camera.look_at((0, -4, 0), (0, 0, 0), width=5, height=3)
    img = rc.render(blob_volume(8), PEAK, cam, rc.Settings(sample_distance=0.2))
    assert img.shape == (3, 5, 4)
    assert img.dtype == np.float32


def test_render_centre_pixel_by_hand():
    cam = rc.Camera.look_at((-3, 0, 0), (0, 0, 0), width=3, height=3)
    img = rc.render(constant_volume(), RAMP, cam, rc.Settings(**HAND))
    np.testing.assert_allclose(img[1, 1], [0.46875, 0.234375, 0.46875, 0.9375], atol=1e-5)


def test_render_missed_pixels_are_the_background_with_zero_alpha():
    cam = rc.Camera.look_at((0, -4, 0), (0, 0, 0), fov=90.0, width=8, height=8)
    img = rc.render(constant_volume(), RAMP, cam, rc.Settings(background=(0.2, 0.4, 0.6)))
    for row, col in [(0, 0), (0, 7), (7, 0), (7, 7)]:
        np.testing.assert_allclose(img[row, col], [0.2, 0.4, 0.6, 0.0], atol=1e-6)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("supersampling", [1, 2])
def test_render_agrees_with_cast_pixel_pixel_by_pixel(method, supersampling):
    vol = blob_volume()
    cam = rc.Camera.look_at((0.4, -3.2, 0.9), (0, 0, 0), fov=40.0, width=6, height=5)
    s = rc.Settings(method=method, sample_distance=0.09, supersampling=supersampling,
                    background=(0.1, 0.2, 0.3), density_matching_value=0.45,
                    opacity_cutoff=0.9)
    img = rc.render(vol, PEAK, cam, s)
    for row in range(5):
        for col in range(6):
            records = rc.cast_pixel(vol, PEAK, cam, row, col, s)
            assert len(records) == supersampling ** 2
            want = np.mean([np.asarray(r.color, np.float64) for r in records], axis=0)
            np.testing.assert_allclose(img[row, col], want, atol=1e-5,
                                       err_msg=f"pixel ({row}, {col}), {method}")


@pytest.mark.parametrize("method", ["accumulate", "first"])
def test_early_ray_termination_does_not_change_the_image(method):
    # once T is true, C and O no longer change: ERT only saves work
    vol = blob_volume()
    cam = rc.Camera.look_at((0, -3.5, 0.2), (0, 0, 0), width=8, height=8)
    s = rc.Settings(method=method, sample_distance=0.05, opacity_cutoff=0.6,
                    density_matching_value=0.4)
    off = rc.render(vol, PEAK, cam, s)
    on = rc.render(vol, PEAK, cam, s.replace(early_ray_termination=True))
    np.testing.assert_allclose(on, off, atol=1e-5)


def test_render_of_a_placed_volume_agrees_with_cast_ray():
    m = np.eye(4)
    m[:3, :3] = np.diag([1.5, 0.8, 1.2]) @ np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]])
    m[:3, 3] = [0.5, 1.0, -0.3]
    data = blob_volume(10).data
    vol = rc.Volume(data, spacing=(1, 1, 1.5), matrix=m, value_range=(0, 1))
    cam = rc.Camera.look_at((0.5, -4.0, 0.5), (0.5, 1.0, -0.3), width=5, height=4)
    s = rc.Settings(sample_distance=0.08)
    img = rc.render(vol, PEAK, cam, s)
    for row in range(4):
        for col in range(5):
            o, d = cam.ray(row, col)
            np.testing.assert_allclose(img[row, col], rc.cast_ray(vol, PEAK, o, d, s).color,
                                       atol=1e-5)


def test_render_reports_increasing_progress_ending_at_one():
    seen = []
    cam = rc.Camera.look_at((0, -4, 0), (0, 0, 0), width=16, height=16)
    rc.render(blob_volume(8), PEAK, cam, rc.Settings(sample_distance=0.1), progress=seen.append)
    assert seen, "progress was never called"
    assert all(0.0 <= f <= 1.0 for f in seen)
    assert all(b >= a for a, b in zip(seen, seen[1:]))
    assert seen[-1] == 1.0


def test_render_cancel_raises_render_cancelled():
    cam = rc.Camera.look_at((0, -4, 0), (0, 0, 0), width=16, height=16)
    with pytest.raises(rc.RenderCancelled):
        rc.render(blob_volume(8), PEAK, cam, rc.Settings(sample_distance=0.1),
                  cancel=lambda: True)


def test_render_not_cancelled_when_cancel_returns_false():
    calls = []

    def cancel():
        calls.append(1)
        return False

    cam = rc.Camera.look_at((0, -4, 0), (0, 0, 0), width=8, height=8)
    img = rc.render(blob_volume(8), PEAK, cam, rc.Settings(sample_distance=0.1), cancel=cancel)
    assert img.shape == (8, 8, 4)
    assert calls, "cancel was never asked"


# -- long rays, empty space, many rays ---------------------------------------------------------

def shell_in_empty_space(n=24):
    # zero outside a radius of 0.8 (whole empty macrocells in the corners), a soft shell inside
    x, y, z = np.meshgrid(*[np.linspace(-1, 1, n)] * 3, indexing="ij")
    r = np.sqrt(x ** 2 + (y - 0.05) ** 2 + z ** 2)
    data = np.where(r < 0.8, 0.95 * np.exp(-((r - 0.5) / 0.12) ** 2) + 0.3 * (r < 0.2), 0.0)
    return rc.Volume(np.clip(data, 0, 1).astype(np.float32), value_range=(0.0, 1.0))


# clear up to 0.2 (empty space can be skipped), then a ramp
CLEAR_LOW = rc.TransferFunction([(0.0, (0, 0, 0, 0)), (0.2, (0.5, 0.5, 0.5, 0.0)),
                                 (0.6, (1.0, 0.3, 0.1, 0.4)), (1.0, (1.0, 1.0, 0.8, 0.8))])
# alpha zero at every key but one, positive between keys
TENT = rc.TransferFunction([(0.0, (0, 0, 0, 0)), (0.35, (0.1, 0.9, 0.2, 0.0)),
                            (0.4, (0.2, 0.8, 0.3, 0.9)), (0.45, (0.3, 0.7, 0.4, 0.0))])


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("ert", [False, True])
@pytest.mark.parametrize("tf", [CLEAR_LOW, TENT], ids=["clear_low", "tent"])
def test_render_agrees_with_cast_ray_on_long_rays_through_empty_space(method, ert, tf):
    vol = shell_in_empty_space()
    cam = rc.Camera.look_at((1.2, -3.0, 1.4), (0, 0, 0), fov=55.0, width=7, height=6)
    s = rc.Settings(method=method, sample_distance=0.013, supersampling=2,
                    early_ray_termination=ert, opacity_cutoff=0.7,
                    density_matching_value=0.42, background=(0.3, 0.1, 0.2))
    img = rc.render(vol, tf, cam, s)
    for row in range(6):
        for col in range(7):
            records = rc.cast_pixel(vol, tf, cam, row, col, s)
            want = np.mean([np.asarray(r.color, np.float64) for r in records], axis=0)
            np.testing.assert_allclose(img[row, col], want, atol=1e-5,
                                       err_msg=f"pixel ({row}, {col}), {method}")


@pytest.mark.parametrize("method", METHODS)
def test_render_agrees_with_cast_ray_on_a_large_image(method):
    # more rays than fit in one working set
    vol = shell_in_empty_space(16)
    cam = rc.Camera.look_at((0.3, -3.0, 0.8), (0, 0, 0), fov=50.0, width=96, height=90)
    s = rc.Settings(method=method, sample_distance=0.06, opacity_cutoff=0.8,
                    density_matching_value=0.45)
    img = rc.render(vol, CLEAR_LOW, cam, s)
    rng = np.random.default_rng(7)
    for row, col in zip(rng.integers(0, 90, 40), rng.integers(0, 96, 40)):
        o, d = cam.ray(int(row), int(col))
        np.testing.assert_allclose(img[row, col], rc.cast_ray(vol, CLEAR_LOW, o, d, s).color,
                                   atol=1e-5, err_msg=f"pixel ({row}, {col})")


def test_average_over_a_long_ray_is_the_mean_of_its_densities():
    vol = shell_in_empty_space()
    grey = rc.TransferFunction([(0.0, (0, 0, 0, 1)), (1.0, (1, 1, 1, 1))])  # C = mean density
    r = rc.cast_ray(vol, grey, np.array([-3.0, 0.01, 0.02]), np.array([1.0, 0.0, 0.0]),
                    rc.Settings(method="average", sample_distance=0.0005))
    assert len(r.t) == 4000
    mean = float(np.mean(np.asarray(r.densities, np.float64)))
    assert float(r.color[0]) == pytest.approx(mean, abs=1e-6)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("ert", [False, True])
def test_record_colour_is_its_last_composited_sample(method, ert):
    # with a black background the pixel is (C, O) of the last recorded sample
    vol = shell_in_empty_space()
    s = rc.Settings(method=method, sample_distance=0.017, early_ray_termination=ert,
                    opacity_cutoff=0.6, density_matching_value=0.42)
    for origin in ([-3.0, 0.05, 0.1], [-3.0, 0.4, -0.3], [-3.0, 0.9, 0.9]):
        r = rc.cast_ray(vol, CLEAR_LOW, np.array(origin), np.array([1.0, 0.0, 0.0]), s)
        assert len(r.composited_opacities) == len(r.t)
        last = np.r_[r.composited_colors[-1], r.composited_opacities[-1]]
        np.testing.assert_allclose(r.color, last, atol=1e-6)
        if ert and r.termination_index is not None:
            assert len(r.t) == r.termination_index + 1


def corner_blob_volume(n=32):
    # zero everywhere except a blob in the (+x, +y, +z) octant: most macrocells are empty
    x, y, z = np.meshgrid(*[np.linspace(-1, 1, n)] * 3, indexing="ij")
    r = np.sqrt((x - 0.6) ** 2 + (y - 0.6) ** 2 + (z - 0.6) ** 2)
    data = np.where(r < 0.3, 1.0 - r / 0.3, 0.0)
    return rc.Volume(data.astype(np.float32), value_range=(0.0, 1.0))


# f(0) is not clear: premultiplied f(0) = (0.1, 0.2, 0.3), 0.5
OFFSET = rc.TransferFunction([(0.0, (0.2, 0.4, 0.6, 0.5)), (1.0, (1.0, 0.5, 0.0, 1.0))])


def test_render_first_without_a_crossing_is_the_colour_of_density_zero():
    # a ray through the grid that never reaches Y gives (C, O) = f(0) (design.md, "first"),
    # also where the renderer may skip empty space
    vol = corner_blob_volume()
    cam = rc.Camera.look_at((0, -4, 0), (0, 0, 0), fov=40.0, width=9, height=9)
    s = rc.Settings(method="first", density_matching_value=0.5, sample_distance=0.05)
    img = rc.render(vol, OFFSET, cam, s)
    # the lower-left pixels see only zeros (the blob is up and to the right)
    for row, col in [(6, 2), (5, 3), (7, 1), (4, 4)]:
        o, d = cam.ray(row, col)
        r = rc.cast_ray(vol, OFFSET, o, d, s)
        assert r.hit and r.termination_index is None
        np.testing.assert_allclose(r.color, [0.1, 0.2, 0.3, 0.5], atol=1e-6)
        np.testing.assert_allclose(img[row, col], [0.1, 0.2, 0.3, 0.5], atol=1e-6,
                                   err_msg=f"pixel ({row}, {col})")


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("tf", [CLEAR_LOW, OFFSET], ids=["clear_low", "offset"])
def test_render_agrees_with_cast_ray_around_a_small_occupied_region(method, tf):
    vol = corner_blob_volume()
    cam = rc.Camera.look_at((0.5, -3.5, 0.8), (0.2, 0, 0.2), fov=50.0, width=8, height=7)
    s = rc.Settings(method=method, sample_distance=0.021, density_matching_value=0.3,
                    opacity_cutoff=0.8, supersampling=2)
    img = rc.render(vol, tf, cam, s)
    for row in range(7):
        for col in range(8):
            records = rc.cast_pixel(vol, tf, cam, row, col, s)
            want = np.mean([np.asarray(r.color, np.float64) for r in records], axis=0)
            np.testing.assert_allclose(img[row, col], want, atol=1e-5,
                                       err_msg=f"pixel ({row}, {col}), {method}")


@pytest.mark.parametrize("method", METHODS)
def test_render_agrees_with_cast_ray_from_a_camera_inside_the_grid(method):
    # every ray starts inside the box (t_in = 0)
    vol = corner_blob_volume(24)
    cam = rc.Camera.look_at((-0.2, -0.3, -0.1), (0.6, 0.6, 0.6), fov=70.0, width=6, height=6)
    s = rc.Settings(method=method, sample_distance=0.02, density_matching_value=0.3)
    img = rc.render(vol, CLEAR_LOW, cam, s)
    for row in range(6):
        for col in range(6):
            o, d = cam.ray(row, col)
            r = rc.cast_ray(vol, CLEAR_LOW, o, d, s)
            assert r.hit and r.t_in == 0.0
            np.testing.assert_allclose(img[row, col], r.color, atol=1e-5,
                                       err_msg=f"pixel ({row}, {col}), {method}")
