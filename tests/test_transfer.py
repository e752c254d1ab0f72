"""Specification tests for the transfer function, opacity correction and the histogram.

design.md, "Transfer function": rows (density, (r, g, b, a)), >= 1 row, sorted by density
(stable for equal keys); linear RGBA between rows; below the first key the first row's colour
holds, above the last key the last row's; equal keys make a step, the later row wins at the key.
Opacity correction: a' = 1 - (1 - a)^(L / reference_distance), computed stably.
"""

import json
import math

import numpy as np
import pytest

import raycast_core as rc

A = (0.1, 0.2, 0.3, 0.4)
B = (0.5, 0.6, 0.7, 0.8)
C = (0.9, 0.8, 0.7, 0.6)
D = (0.0, 1.0, 0.0, 1.0)


def lookup(tf, *densities):
    out = tf(np.asarray(densities, dtype=np.float32))
    return np.asarray(out, dtype=np.float64)


# -- evaluation ---------------------------------------------------------------------------

def test_output_is_float32_with_one_rgba_row_per_density():
    tf = rc.TransferFunction([(0.0, (0, 0, 0, 0)), (1.0, (1, 1, 1, 0.3))])
    out = tf(np.linspace(0, 1, 7, dtype=np.float32))
    assert out.dtype == np.float32
    assert out.shape == (7, 4)


def test_linear_interpolation_between_two_rows():
    # Bucky preset: 0 clear, 1.0 -> (1, 1, 1, 0.3). Halfway: (0.5, 0.5, 0.5, 0.15);
    # a quarter: (0.25, 0.25, 0.25, 0.075).
    tf = rc.TransferFunction([(0.0, (0, 0, 0, 0)), (1.0, (1, 1, 1, 0.3))])
    np.testing.assert_allclose(lookup(tf, 0.5, 0.25),
                               [[0.5, 0.5, 0.5, 0.15], [0.25, 0.25, 0.25, 0.075]], atol=1e-6)


def test_interpolation_between_interior_keys_uses_the_enclosing_rows():
    # rows at 0.2 (A) and 0.6 (B); d = 0.3 is a quarter of the way: A + 0.25 (B - A)
    # = (0.2, 0.3, 0.4, 0.5).
    tf = rc.TransferFunction([(0.2, A), (0.6, B), (1.0, C)])
    np.testing.assert_allclose(lookup(tf, 0.3)[0], [0.2, 0.3, 0.4, 0.5], atol=1e-6)
    # d = 0.8 is halfway between B (0.6) and C (1.0): (0.7, 0.7, 0.7, 0.7)
    np.testing.assert_allclose(lookup(tf, 0.8)[0], [0.7, 0.7, 0.7, 0.7], atol=1e-6)


def test_values_at_the_keys_are_the_rows_colours():
    tf = rc.TransferFunction([(0.2, A), (0.6, B), (1.0, C)])
    np.testing.assert_allclose(lookup(tf, 0.2, 0.6, 1.0), [A, B, C], atol=1e-6)


def test_a_single_row_gives_its_colour_everywhere():
    tf = rc.TransferFunction([(0.4, B)])
    out = lookup(tf, 0.0, 0.1, 0.4, 0.9, 1.0)
    np.testing.assert_allclose(out, [B] * 5, atol=1e-7)


def test_below_the_first_key_the_first_colour_holds():
    # seed bug: extrapolated below the first key
    tf = rc.TransferFunction([(0.3, A), (0.7, B)])
    np.testing.assert_allclose(lookup(tf, 0.0, 0.1, 0.29), [A] * 3, atol=1e-7)


def test_above_the_last_key_the_last_colour_holds():
    # seed bug: extrapolated above the last key
    tf = rc.TransferFunction([(0.3, A), (0.7, B)])
    np.testing.assert_allclose(lookup(tf, 0.71, 0.9, 1.0), [B] * 3, atol=1e-7)


def test_duplicate_keys_make_a_step_where_the_later_row_wins_at_the_key():
    # rows 0 A, 0.5 B, 0.5 C, 1 D: left of 0.5 it ramps A -> B, at 0.5 it is C, right of 0.5
    # it ramps C -> D.
    tf = rc.TransferFunction([(0.0, A), (0.5, B), (0.5, C), (1.0, D)])
    at_key = lookup(tf, 0.5)[0]
    np.testing.assert_allclose(at_key, C, atol=1e-7)
    # d = 0.25: halfway A -> B = (0.3, 0.4, 0.5, 0.6)
    np.testing.assert_allclose(lookup(tf, 0.25)[0], [0.3, 0.4, 0.5, 0.6], atol=1e-6)
    # d = 0.75: halfway C -> D = (0.45, 0.9, 0.35, 0.8)
    np.testing.assert_allclose(lookup(tf, 0.75)[0], [0.45, 0.9, 0.35, 0.8], atol=1e-6)
    # just below the key: close to B (not C)
    np.testing.assert_allclose(lookup(tf, 0.4999)[0], B, atol=1e-3)


def test_duplicate_top_keys_give_the_later_row_at_and_above_the_key_without_nan():
    # seed bug: NaN for duplicate top keys (division by a zero key gap)
    tf = rc.TransferFunction([(0.0, A), (0.8, B), (0.8, C)])
    out = lookup(tf, 0.8, 0.9, 1.0)
    assert np.all(np.isfinite(out))
    np.testing.assert_allclose(out, [C] * 3, atol=1e-7)
    # d = 0.4: halfway A -> B
    np.testing.assert_allclose(lookup(tf, 0.4)[0], [0.3, 0.4, 0.5, 0.6], atol=1e-6)


def test_duplicate_first_keys_hold_the_first_row_below_and_the_later_row_at_the_key():
    tf = rc.TransferFunction([(0.2, A), (0.2, B), (1.0, C)])
    np.testing.assert_allclose(lookup(tf, 0.1)[0], A, atol=1e-7)
    np.testing.assert_allclose(lookup(tf, 0.2)[0], B, atol=1e-7)
    # d = 0.6: halfway B -> C = (0.7, 0.7, 0.7, 0.7)
    np.testing.assert_allclose(lookup(tf, 0.6)[0], [0.7] * 4, atol=1e-6)


def test_three_equal_keys_the_last_one_wins_at_the_key():
    tf = rc.TransferFunction([(0.0, D), (0.5, A), (0.5, B), (0.5, C), (1.0, D)])
    np.testing.assert_allclose(lookup(tf, 0.5)[0], C, atol=1e-7)


def test_unsorted_rows_are_sorted_stably_by_density():
    tf = rc.TransferFunction([(1.0, D), (0.5, B), (0.0, A), (0.5, C)])
    keys = [k for k, _ in tf.rows]
    colours = [tuple(c) for _, c in tf.rows]
    assert keys == [0.0, 0.5, 0.5, 1.0]
    # B came before C in the input, so it stays before C: C (the later) wins at 0.5
    np.testing.assert_allclose(colours, [A, B, C, D], atol=1e-7)
    np.testing.assert_allclose(lookup(tf, 0.5)[0], C, atol=1e-7)


def test_keys_and_colors_arrays_follow_the_sorted_rows():
    tf = rc.TransferFunction([(0.6, B), (0.2, A)])
    np.testing.assert_allclose(np.asarray(tf.keys), [0.2, 0.6], atol=1e-7)
    assert np.asarray(tf.colors).shape == (2, 4)
    np.testing.assert_allclose(np.asarray(tf.colors), [A, B], atol=1e-7)


def test_alpha_exactly_zero_and_exactly_one_are_kept_exactly():
    tf = rc.TransferFunction([(0.0, (1, 0, 0, 0)), (1.0, (0, 1, 0, 1))])
    out = tf(np.array([0.0, 1.0], dtype=np.float32))
    assert out[0, 3] == 0.0
    assert out[1, 3] == 1.0
    assert np.all((out >= 0) & (out <= 1))


def test_the_input_rows_list_is_not_modified():
    rows = [(1.0, D), (0.0, A)]
    rc.TransferFunction(rows)
    assert rows == [(1.0, D), (0.0, A)]


# -- bad rows ------------------------------------------------------------------------------

@pytest.mark.parametrize("bad_index, bad_row, shown", [
    (1, (float("nan"), (1, 1, 1, 1)), "nan"),
    (1, (-0.1, (1, 1, 1, 1)), "-0.1"),
    (1, (1.5, (1, 1, 1, 1)), "1.5"),
    (1, (0.5, (1.2, 1, 1, 1)), "1.2"),
    (1, (0.5, (1, 1, 1, -0.25)), "-0.25"),
    (1, (0.5, (1, 1, float("nan"), 1)), "nan"),
])
def test_bad_row_value_is_a_value_error_naming_the_row_and_the_value(bad_index, bad_row, shown):
    rows = [(0.0, (0, 0, 0, 0)), bad_row, (1.0, (1, 1, 1, 1))]
    with pytest.raises(ValueError) as err:
        rc.TransferFunction(rows)
    msg = str(err.value).lower()
    assert str(bad_index) in msg
    assert shown in msg


def test_a_colour_with_three_components_is_a_value_error_naming_the_row():
    with pytest.raises(ValueError) as err:
        rc.TransferFunction([(0.0, (0, 0, 0, 0)), (0.5, (1, 1, 1)), (1.0, (1, 1, 1, 1))])
    assert "1" in str(err.value)


def test_zero_rows_is_a_value_error():
    with pytest.raises(ValueError):
        rc.TransferFunction([])


# -- JSON ----------------------------------------------------------------------------------

def test_json_round_trip_keeps_the_rows():
    tf = rc.TransferFunction([(0.0, (0, 0, 0, 0)), (0.556, (1, 0, 0, 0.3)), (1.0, (0, 0, 1, 0.7))])
    text = tf.to_json()
    assert isinstance(text, str)
    json.loads(text)  # valid JSON
    back = rc.TransferFunction.from_json(text)
    assert [k for k, _ in back.rows] == pytest.approx([0.0, 0.556, 1.0])
    np.testing.assert_allclose([c for _, c in back.rows], [c for _, c in tf.rows])
    d = np.linspace(0, 1, 11, dtype=np.float32)
    np.testing.assert_array_equal(back(d), tf(d))


def test_save_and_load_round_trip(tmp_path):
    tf = rc.TransferFunction([(0.0, (0, 0, 0, 0)), (0.353, (0, 1, 0, 0.5)),
                              (0.435, (1, 1, 0, 0.7)), (1.0, (0, 0, 0, 0))])
    path = tmp_path / "hazelnut.json"
    tf.save(path)
    back = rc.TransferFunction.load(path)
    d = np.linspace(0, 1, 21, dtype=np.float32)
    np.testing.assert_array_equal(back(d), tf(d))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["hazelnut.json"]


def test_load_of_corrupt_json_is_a_value_error_naming_the_file(tmp_path):
    path = tmp_path / "broken_table.json"
    path.write_text('{"rows": [[0.0, [0, 0, 0, 0]], ')
    with pytest.raises(ValueError) as err:
        rc.TransferFunction.load(path)
    assert "broken_table.json" in str(err.value)


def test_load_of_json_with_a_bad_row_is_a_value_error(tmp_path):
    good = json.loads(rc.TransferFunction([(0.0, (0, 0, 0, 0)), (1.0, (1, 1, 1, 1))]).to_json())

    def spoil(node):
        # replace every number 1 (a key or a colour component) with 7.5, outside [0, 1]
        if isinstance(node, dict):
            return {k: spoil(v) for k, v in node.items()}
        if isinstance(node, list):
            return [spoil(v) for v in node]
        if isinstance(node, (int, float)) and not isinstance(node, bool) and node == 1:
            return 7.5
        return node

    bad = json.dumps(spoil(good))
    assert bad != json.dumps(good)
    path = tmp_path / "bad_row.json"
    path.write_text(bad)
    with pytest.raises(ValueError):
        rc.TransferFunction.load(path)


def test_load_of_a_missing_file_or_a_folder_names_it(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"transfer function file not found: .*nope\.json"):
        rc.TransferFunction.load(tmp_path / "nope.json")
    with pytest.raises(IsADirectoryError, match="got a directory"):
        rc.TransferFunction.load(tmp_path)


def test_save_into_a_missing_folder_names_it_and_writes_nothing(tmp_path):
    tf = rc.TransferFunction([(0.0, (0, 0, 0, 0)), (1.0, (1, 1, 1, 1))])
    with pytest.raises(FileNotFoundError, match=r"the folder .*missing does not exist"):
        tf.save(tmp_path / "missing" / "t.json")
    with pytest.raises(IsADirectoryError, match="it is a folder"):
        tf.save(tmp_path)
    assert list(tmp_path.iterdir()) == []


# -- opacity correction --------------------------------------------------------------------

def test_correction_is_identity_at_the_reference_distance():
    a = np.array([0.0, 0.1, 0.5, 0.9, 1.0])
    np.testing.assert_allclose(rc.correct_opacity(a, 0.1), a, atol=1e-7)


def test_correction_doubles_the_exponent_for_a_double_segment():
    # 1 - (1 - 0.5)^2 = 0.75 ; 1 - (1 - 0.2)^2 = 0.36
    np.testing.assert_allclose(rc.correct_opacity(np.array([0.5, 0.2]), 0.2), [0.75, 0.36],
                               atol=1e-7)


def test_correction_for_a_half_segment_is_the_square_root():
    # 1 - (1 - 0.75)^0.5 = 1 - 0.5 = 0.5
    np.testing.assert_allclose(rc.correct_opacity(np.array([0.75]), 0.05), [0.5], atol=1e-7)


def test_correction_uses_the_given_reference_distance():
    # L = ref -> identity; L = 2 ref -> 0.75 for a = 0.5
    np.testing.assert_allclose(rc.correct_opacity(np.array([0.5]), 0.3, reference_distance=0.3),
                               [0.5], atol=1e-7)
    np.testing.assert_allclose(rc.correct_opacity(np.array([0.5]), 0.6, reference_distance=0.3),
                               [0.75], atol=1e-7)


def test_correction_keeps_alpha_one_at_one_for_any_length():
    for length in (1e-12, 1e-6, 0.01, 0.1, 3.0):
        out = np.asarray(rc.correct_opacity(np.array([1.0]), length))
        assert out[0] == 1.0, length


def test_correction_keeps_alpha_zero_at_zero():
    for length in (1e-12, 0.01, 0.1, 3.0):
        out = np.asarray(rc.correct_opacity(np.array([0.0]), length))
        assert out[0] == 0.0, length


def test_correction_is_accurate_for_tiny_segment_lengths():
    # a' = 1 - 0.5^(L/ref) = -expm1((L/ref) ln 0.5) ~ (L/ref) ln 2 for tiny L.
    # The naive formula loses all precision here (0.5**1e-13 rounds to 1 in float32).
    length = 1e-14
    expected = -math.expm1(length / 0.1 * math.log(0.5))  # 6.931e-14
    out = float(np.asarray(rc.correct_opacity(np.array([0.5]), length))[0])
    assert out == pytest.approx(expected, rel=1e-5, abs=0)


def test_correction_accepts_per_sample_lengths():
    # L = (0.1, 0.2, 0.05) for a = 0.75: (0.75, 1 - 0.25^2, 1 - 0.25^0.5) = (0.75, 0.9375, 0.5)
    out = rc.correct_opacity(np.array([0.75, 0.75, 0.75]), np.array([0.1, 0.2, 0.05]))
    np.testing.assert_allclose(out, [0.75, 0.9375, 0.5], atol=1e-7)


def test_correction_result_stays_in_the_unit_interval():
    a = np.linspace(0, 1, 101)
    for length in (1e-9, 0.001, 0.1, 1.0, 50.0):
        out = np.asarray(rc.correct_opacity(a, length))
        assert np.all(np.isfinite(out))
        assert np.all((out >= 0) & (out <= 1))


# -- histogram and suggestion ----------------------------------------------------------------

def _histogram_volume():
    # uint8 densities: 0, 10/255 = 0.039, 51/255 = 0.2, 128/255 = 0.502, 255/255 = 1 (x2)
    data = np.array([0, 10, 51, 128, 255, 255], dtype=np.uint8).reshape(6, 1, 1)
    return rc.Volume(data)


def test_histogram_edges_span_the_density_range():
    h = rc.histogram(_histogram_volume(), bins=4)
    np.testing.assert_allclose(np.asarray(h.edges), [0.0, 0.25, 0.5, 0.75, 1.0], atol=1e-7)


def test_full_histogram_counts_every_voxel():
    # bins [0, .25) [.25, .5) [.5, .75) [.75, 1]: 0, 0.039, 0.2 | - | 0.502 | 1, 1
    h = rc.histogram(_histogram_volume(), bins=4)
    np.testing.assert_array_equal(np.asarray(h.full), [3, 0, 1, 2])


def test_cropped_histogram_drops_densities_below_the_threshold():
    # ignore_below = 0.07 drops 0 and 0.039; 0.2 stays in bin 0
    h = rc.histogram(_histogram_volume(), bins=4, ignore_below=0.07)
    np.testing.assert_array_equal(np.asarray(h.cropped), [1, 0, 1, 2])


def test_cropped_histogram_is_zero_in_bins_entirely_below_the_threshold():
    h = rc.histogram(_histogram_volume(), bins=10, ignore_below=0.3)
    cropped = np.asarray(h.cropped)
    assert np.all(cropped[:3] == 0)          # bins [0, .1) [.1, .2) [.2, .3)
    assert cropped.sum() == 3                # 0.502, 1, 1


def test_histogram_default_has_256_bins():
    h = rc.histogram(_histogram_volume())
    assert np.asarray(h.edges).shape == (257,)
    assert np.asarray(h.full).shape == (256,)
    assert np.asarray(h.cropped).shape == (256,)
    assert int(np.asarray(h.full).sum()) == 6


def test_suggested_table_starts_clear_at_density_zero():
    x, y, z = np.meshgrid(*[np.linspace(-1, 1, 16)] * 3, indexing="ij")
    r = np.sqrt(x * x + y * y + z * z)
    data = (np.exp(-((r - 0.6) / 0.1) ** 2) * 200).astype(np.uint8)
    tf = rc.TransferFunction.suggest(rc.Volume(data))
    assert isinstance(tf, rc.TransferFunction)
    first_key, first_colour = tf.rows[0]
    assert first_key == 0.0
    assert first_colour[3] == 0.0
    assert len(tf.rows) >= 2
