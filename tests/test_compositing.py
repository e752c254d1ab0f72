"""Specification tests for `composite`: the four compositing methods of design.md.

n counts samples from 1 in the design; `termination_index` is 0-based. Hand derivations are in
comments; `reference` is a plain sequential transcription of the design's recurrences, used to
cross-check longer sequences.
"""

import math

import numpy as np
import pytest

import raycast_core as rc

# RAMP: f(d) = (d, d/2, 1 - d, d) -- distinct channels, alpha = d.
RAMP_ROWS = [(0.0, (0.0, 0.0, 1.0, 0.0)), (1.0, (1.0, 0.5, 0.0, 1.0))]
# OFFSET: f(d) = (0.2 + 0.8 d, 0.4 + 0.1 d, 0.6 - 0.6 d, 0.5 + 0.5 d) -- f(0) is not clear.
OFFSET_ROWS = [(0.0, (0.2, 0.4, 0.6, 0.5)), (1.0, (1.0, 0.5, 0.0, 1.0))]
RAMP = rc.TransferFunction(RAMP_ROWS)
OFFSET = rc.TransferFunction(OFFSET_ROWS)


# -- an independent sequential reference -------------------------------------------------------

def ref_tf(rows, d):
    rows = sorted(rows, key=lambda r: r[0])  # Python's sort is stable
    keys = [k for k, _ in rows]
    if d < keys[0]:
        return list(rows[0][1])
    if d >= keys[-1]:
        return list(rows[-1][1])
    i = max(j for j, k in enumerate(keys) if k <= d)
    (k0, c0), (k1, c1) = rows[i], rows[i + 1]
    w = (d - k0) / (k1 - k0)
    return [a + w * (b - a) for a, b in zip(c0, c1)]


def premultiplied(c):
    return [c[0] * c[3], c[1] * c[3], c[2] * c[3]], c[3]


def reference(rows, densities, settings, lengths=None):
    """Return (composited colours, composited opacities, termination index) per the design."""
    s = settings
    if lengths is None:
        lengths = [s.sample_distance] * len(densities)
    Cs, Os, term = [], [], None
    C, O = [0.0, 0.0, 0.0], 0.0
    done = False
    for n, d in enumerate(densities):
        if not done:
            if s.method == "accumulate":
                c = ref_tf(rows, d)
                o = c[3]
                if s.opacity_correction:
                    o = 1.0 - (1.0 - o) ** (lengths[n] / s.reference_distance)
                C = [C[k] + (1 - O) * o * c[k] for k in range(3)]
                O = O + (1 - O) * o
                if O >= s.opacity_cutoff:
                    done, term = True, n
            elif s.method == "average":
                C, O = premultiplied(ref_tf(rows, sum(densities[:n + 1]) / (n + 1)))
            elif s.method == "maximum":
                C, O = premultiplied(ref_tf(rows, max(densities[:n + 1])))
            elif s.method == "first":
                if d >= s.density_matching_value:
                    C, O = premultiplied(ref_tf(rows, s.density_matching_value))
                    done, term = True, n
                else:
                    C, O = premultiplied(ref_tf(rows, 0.0))
        Cs.append(list(C))
        Os.append(O)
        if done and s.early_ray_termination:
            break
    return Cs, Os, term


def run(densities, tf=RAMP, lengths=None, **settings):
    s = rc.Settings(**settings)
    d = np.asarray(densities, dtype=np.float32)
    if lengths is None:
        return rc.composite(d, tf, s)
    return rc.composite(d, tf, s, segment_lengths=np.asarray(lengths, dtype=np.float64))


def check(result, colours, opacities, termination):
    np.testing.assert_allclose(np.asarray(result.composited_colors, np.float64), colours,
                               atol=1e-6)
    np.testing.assert_allclose(np.asarray(result.composited_opacities, np.float64), opacities,
                               atol=1e-6)
    assert result.termination_index == termination
    np.testing.assert_allclose(np.asarray(result.color, np.float64),
                               list(colours[-1]) + [opacities[-1]], atol=1e-6)


# -- accumulate ----------------------------------------------------------------------------------

def test_accumulate_two_samples_by_hand():
    # d = 0.5, 0.5 with RAMP: c = (0.5, 0.25, 0.5), o = 0.5 (no correction)
    # n=1: C = 0.5 c = (0.25, 0.125, 0.25), O = 0.5
    # n=2: C = C1 + 0.5 * 0.5 c = (0.375, 0.1875, 0.375), O = 0.5 + 0.5 * 0.5 = 0.75
    r = run([0.5, 0.5], opacity_correction=False)
    check(r, [[0.25, 0.125, 0.25], [0.375, 0.1875, 0.375]], [0.5, 0.75], None)


def test_accumulate_colors_and_opacities_fields_without_correction():
    r = run([0.5, 0.25], opacity_correction=False)
    np.testing.assert_allclose(r.colors, [[0.5, 0.25, 0.5, 0.5], [0.25, 0.125, 0.75, 0.25]],
                               atol=1e-6)
    np.testing.assert_allclose(r.opacities, [0.5, 0.25], atol=1e-6)


def test_accumulate_the_sample_that_reaches_the_cutoff_is_included():
    # seed bug: the cutoff sample was dropped.
    # O = 0.5, 0.75 (= cutoff, exact in binary) -> T at n=2, index 1; C2 = (0.375, 0.1875, 0.375)
    r = run([0.5, 0.5, 0.5], opacity_correction=False, opacity_cutoff=0.75,
            early_ray_termination=True)
    assert r.termination_index == 1
    np.testing.assert_allclose(r.color, [0.375, 0.1875, 0.375, 0.75], atol=1e-6)


def test_accumulate_with_ert_cuts_the_arrays_after_the_terminating_sample():
    r = run([0.5, 0.5, 0.5, 0.5], opacity_correction=False, opacity_cutoff=0.75,
            early_ray_termination=True)
    assert r.termination_index == 1
    for name in ("colors", "opacities", "composited_colors", "composited_opacities"):
        assert len(getattr(r, name)) == 2, name


def test_accumulate_without_ert_keeps_all_samples_and_freezes_after_termination():
    # T at index 1 (O = 0.75); the third sample (d = 1, o = 1) would give O = 1, but C, O freeze.
    r = run([0.5, 0.5, 1.0], opacity_correction=False, opacity_cutoff=0.75,
            early_ray_termination=False)
    check(r, [[0.25, 0.125, 0.25], [0.375, 0.1875, 0.375], [0.375, 0.1875, 0.375]],
          [0.5, 0.75, 0.75], 1)
    assert len(r.colors) == 3
    np.testing.assert_allclose(r.colors[2], [1.0, 0.5, 0.0, 1.0], atol=1e-6)  # still sampled


def test_accumulate_below_the_cutoff_never_terminates():
    # O_n = 1 - 0.5^n stays < 0.99 for n <= 6
    r = run([0.5] * 6, opacity_correction=False, early_ray_termination=True)
    assert r.termination_index is None
    assert len(r.composited_opacities) == 6
    np.testing.assert_allclose(r.composited_opacities, [1 - 0.5 ** n for n in range(1, 7)],
                               atol=1e-6)


def test_accumulate_reaching_full_opacity_terminates_at_that_sample():
    # d = 0, 1: O = 0, 1 -> T at index 1 with the default cutoff 0.99
    r = run([0.0, 1.0, 0.5], opacity_correction=False, early_ray_termination=True)
    assert r.termination_index == 1
    np.testing.assert_allclose(r.color, [1.0, 0.5, 0.0, 1.0], atol=1e-6)


def test_accumulate_opacity_correction_uses_the_sample_distance_by_default():
    # sample_distance 0.2, reference 0.1: o = 1 - (1 - 0.5)^2 = 0.75 for d = 0.5
    # C1 = 0.75 (0.5, 0.25, 0.5) = (0.375, 0.1875, 0.375), O1 = 0.75
    r = run([0.5], sample_distance=0.2)
    np.testing.assert_allclose(r.opacities, [0.75], atol=1e-6)
    check(r, [[0.375, 0.1875, 0.375]], [0.75], None)


def test_accumulate_opacity_correction_uses_each_segment_length():
    # lengths 0.1 (identity) and 0.05 (half): o = 0.5, 1 - sqrt(0.5) = 0.29289
    # O2 = 0.5 + 0.5 * 0.29289 = 0.64645
    r = run([0.5, 0.5], lengths=[0.1, 0.05])
    half = 1 - math.sqrt(0.5)
    np.testing.assert_allclose(r.opacities, [0.5, half], atol=1e-6)
    np.testing.assert_allclose(r.composited_opacities, [0.5, 0.5 + 0.5 * half], atol=1e-6)


def test_accumulate_colors_field_keeps_the_table_alpha_under_correction():
    r = run([0.5], sample_distance=0.2)
    np.testing.assert_allclose(r.colors, [[0.5, 0.25, 0.5, 0.5]], atol=1e-6)


def test_accumulate_without_correction_ignores_the_segment_length():
    r = run([0.5], sample_distance=0.3, opacity_correction=False)
    np.testing.assert_allclose(r.opacities, [0.5], atol=1e-7)


def test_accumulate_matches_the_sequential_reference_on_a_long_ray():
    d = [0.0, 0.1, 0.35, 0.8, 0.2, 0.95, 0.6, 0.05, 0.4, 0.7]
    for ert in (False, True):
        s = dict(sample_distance=0.17, opacity_cutoff=0.9, early_ray_termination=ert)
        Cs, Os, term = reference(OFFSET_ROWS, d, rc.Settings(**s))
        check(run(d, tf=OFFSET, **s), Cs, Os, term)


# -- average --------------------------------------------------------------------------------

def test_average_over_one_sample_is_the_premultiplied_table_colour():
    # seed bug: divided by n - 1 (division by zero at n = 1)
    # f(0.3) = (0.3, 0.15, 0.7, 0.3) -> C = (0.09, 0.045, 0.21), O = 0.3
    r = run([0.3], method="average")
    check(r, [[0.09, 0.045, 0.21]], [0.3], None)


def test_average_uses_the_running_mean_of_all_densities():
    # d = 0.2, 0.6, 1.0 -> means 0.2, 0.4, 0.6; premultiplied f(m) = (m^2, m^2/2, (1-m) m), m
    r = run([0.2, 0.6, 1.0], method="average")
    check(r, [[0.04, 0.02, 0.16], [0.16, 0.08, 0.24], [0.36, 0.18, 0.24]], [0.2, 0.4, 0.6],
          None)


def test_average_never_terminates_even_with_ert_and_full_opacity():
    r = run([1.0, 1.0, 1.0], method="average", early_ray_termination=True)
    assert r.termination_index is None
    assert len(r.composited_opacities) == 3


def test_average_uses_the_table_alpha_without_correction():
    # sample_distance 0.2 would give 0.75 under correction; average keeps 0.5:
    # premultiplied f(0.5) = 0.5 (0.5, 0.25, 0.5) = (0.25, 0.125, 0.25)
    r = run([0.5], method="average", sample_distance=0.2)
    np.testing.assert_allclose(r.opacities, [0.5], atol=1e-6)
    check(r, [[0.25, 0.125, 0.25]], [0.5], None)


# -- maximum --------------------------------------------------------------------------------

def test_maximum_over_one_sample_is_the_premultiplied_table_colour():
    # f(0.7) = (0.7, 0.35, 0.3, 0.7) -> C = (0.49, 0.245, 0.21), O = 0.7
    r = run([0.7], method="maximum")
    check(r, [[0.49, 0.245, 0.21]], [0.7], None)


def test_maximum_keeps_the_running_maximum_not_the_last_comparison():
    # seed bug: compared only with the previous sample, so n=4 (0.6 > 0.5) gave f(0.6).
    # running max 0.2, 0.8, 0.8, 0.8; premult f(0.8) = (0.64, 0.32, 0.16), 0.8
    r = run([0.2, 0.8, 0.5, 0.6], method="maximum")
    check(r, [[0.04, 0.02, 0.16], [0.64, 0.32, 0.16], [0.64, 0.32, 0.16],
              [0.64, 0.32, 0.16]], [0.2, 0.8, 0.8, 0.8], None)


def test_maximum_never_terminates_even_with_ert_and_full_opacity():
    r = run([1.0, 0.2, 1.0], method="maximum", early_ray_termination=True)
    assert r.termination_index is None
    assert len(r.composited_opacities) == 3


def test_maximum_uses_the_table_alpha_without_correction():
    r = run([0.5], method="maximum", sample_distance=0.4)
    np.testing.assert_allclose(r.opacities, [0.5], atol=1e-6)


# -- first ----------------------------------------------------------------------------------
# OFFSET: premult f(0) = (0.1, 0.2, 0.3), 0.5; f(0.5) = (0.6, 0.45, 0.3, 0.75)
# -> premult f(0.5) = (0.45, 0.3375, 0.225), 0.75
F0 = [0.1, 0.2, 0.3]
FY = [0.45, 0.3375, 0.225]


def test_first_before_the_match_is_the_premultiplied_colour_of_density_zero():
    r = run([0.2, 0.6, 0.9], tf=OFFSET, method="first")
    check(r, [F0, FY, FY], [0.5, 0.75, 0.75], 1)


def test_first_gives_the_colour_of_the_matching_value_not_of_the_sample():
    # the terminating sample has d = 0.9, but (C, O) = f(Y) with Y = 0.5
    r = run([0.1, 0.9], tf=OFFSET, method="first")
    np.testing.assert_allclose(r.color, FY + [0.75], atol=1e-6)


def test_first_a_sample_exactly_at_the_matching_value_terminates():
    r = run([0.5], tf=OFFSET, method="first")
    check(r, [FY], [0.75], 0)


def test_first_catches_a_thin_shell_crossed_between_samples():
    # seed bug: matched by rounding to two decimals, so 0.1, 0.3, 0.9, 0.2 (no sample
    # rounding to 0.50) was missed. The value 0.5 is crossed between samples 2 and 3.
    r = run([0.1, 0.3, 0.9, 0.2], tf=OFFSET, method="first")
    check(r, [F0, F0, FY, FY], [0.5, 0.5, 0.75, 0.75], 2)


def test_first_without_a_crossing_gives_density_zero_and_no_termination():
    r = run([0.1, 0.2, 0.49], tf=OFFSET, method="first", early_ray_termination=True)
    check(r, [F0, F0, F0], [0.5, 0.5, 0.5], None)


def test_first_freezes_after_the_match_without_ert():
    # later densities (0.2, 1.0) do not change C, O
    r = run([0.1, 0.7, 0.2, 1.0], tf=OFFSET, method="first", early_ray_termination=False)
    check(r, [F0, FY, FY, FY], [0.5, 0.75, 0.75, 0.75], 1)
    assert len(r.colors) == 4


def test_first_with_ert_cuts_the_arrays_after_the_match():
    r = run([0.1, 0.7, 0.2, 1.0], tf=OFFSET, method="first", early_ray_termination=True)
    assert r.termination_index == 1
    for name in ("colors", "opacities", "composited_colors", "composited_opacities"):
        assert len(getattr(r, name)) == 2, name
    np.testing.assert_allclose(r.color, FY + [0.75], atol=1e-6)


def test_first_uses_the_settings_matching_value():
    # Y = 0.25 is reached by the second sample (0.3); f(0.25) = (0.4, 0.425, 0.45, 0.625)
    # premult = (0.25, 0.265625, 0.28125), 0.625
    r = run([0.1, 0.3], tf=OFFSET, method="first", density_matching_value=0.25)
    check(r, [F0, [0.25, 0.265625, 0.28125]], [0.5, 0.625], 1)


def test_first_uses_the_table_alpha_without_correction():
    r = run([0.1, 0.7], tf=OFFSET, method="first", sample_distance=0.3)
    np.testing.assert_allclose(r.opacities, [0.55, 0.85], atol=1e-6)


# -- all methods ----------------------------------------------------------------------------

@pytest.mark.parametrize("method", ["accumulate", "average", "maximum", "first"])
@pytest.mark.parametrize("ert", [False, True])
def test_each_method_matches_the_sequential_reference(method, ert):
    d = [0.05, 0.3, 0.45, 0.52, 0.9, 0.1, 0.99, 0.0, 0.6]
    s = dict(method=method, sample_distance=0.23, opacity_cutoff=0.8,
             density_matching_value=0.51, early_ray_termination=ert)
    Cs, Os, term = reference(OFFSET_ROWS, d, rc.Settings(**s))
    check(run(d, tf=OFFSET, **s), Cs, Os, term)


@pytest.mark.parametrize("method", ["accumulate", "average", "maximum", "first"])
def test_colors_field_is_the_transfer_function_of_each_density(method):
    d = np.array([0.0, 0.33, 0.5, 1.0], dtype=np.float32)
    r = rc.composite(d, OFFSET, rc.Settings(method=method))
    np.testing.assert_allclose(r.colors, OFFSET(d), atol=1e-7)


@pytest.mark.parametrize("method", ["accumulate", "average", "maximum", "first"])
def test_color_is_the_last_composited_colour_and_opacity(method):
    r = run([0.2, 0.4, 0.8], tf=OFFSET, method=method)
    color = np.asarray(r.color)
    assert color.shape == (4,)
    np.testing.assert_allclose(color[:3], r.composited_colors[-1], atol=1e-7)
    assert color[3] == pytest.approx(float(r.composited_opacities[-1]), abs=1e-7)
