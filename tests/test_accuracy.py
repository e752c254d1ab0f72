"""The speed-against-error report (raycast_core.accuracy), quick version."""

import argparse
import csv

import numpy as np
import pytest

from raycast_core import accuracy
from raycast_core.settings import METHODS

DATASETS = ("marschner_lobb", "shells", "ct_phantom")


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("accuracy")
    # only the attributes the CLI gives; the image size is capped by --quick
    code = accuracy.main(argparse.Namespace(out=str(out), quick=True, size=512))
    with open(out / "accuracy.csv", newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    return code, out, rows


def test_main_returns_zero_and_writes_the_csv_and_the_plot(report):
    code, out, _ = report
    assert code == 0
    assert (out / "accuracy.csv").is_file()
    assert (out / "accuracy.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_csv_has_the_documented_columns(report):
    _, out, _ = report
    with open(out / "accuracy.csv", newline="", encoding="utf-8") as f:
        header = next(csv.reader(f))
    assert tuple(header) == accuracy.COLUMNS


def test_one_row_per_dataset_method_option_and_sample_distance(report):
    _, _, rows = report
    keys = [(r["dataset"], r["method"], r["option"], float(r["sample_distance"])) for r in rows]
    expected = [(d, m, option, sd) for d in DATASETS for m in METHODS
                for option, _ in accuracy.OPTIONS[m] for sd in accuracy.SAMPLE_DISTANCES]
    assert sorted(keys) == sorted(expected)
    assert len(keys) == len(set(keys))


def test_accumulate_has_rows_with_and_without_opacity_correction(report):
    _, _, rows = report
    options = {r["option"] for r in rows if r["method"] == "accumulate"}
    # (issue 6 adds more accumulate options: pre-integration, jitter)
    assert {"opacity_correction", "no_opacity_correction"} <= options


def test_every_row_has_a_time_and_finite_errors(report):
    _, _, rows = report
    for r in rows:
        assert np.isfinite(float(r["seconds"]))      # filled in (its value is not tested)
        assert int(r["samples"]) > 0
        assert 0 <= float(r["rmse"]) <= float(r["max_error"]) <= 1


def test_only_first_has_a_position_error(report):
    _, _, rows = report
    for r in rows:
        if r["method"] == "first":
            assert float(r["position_error"]) >= 0
            assert int(r["hit_mismatch"]) >= 0
        else:
            assert r["position_error"] == "" and r["hit_mismatch"] == ""


@pytest.mark.parametrize("dataset", DATASETS)
def test_accumulate_with_correction_error_shrinks_with_the_sample_distance(report, dataset):
    _, _, rows = report
    cur = sorted((r for r in rows if r["dataset"] == dataset and r["method"] == "accumulate"
                  and r["option"] == "opacity_correction"),
                 key=lambda r: -float(r["sample_distance"]))
    errors = [float(r["rmse"]) for r in cur]
    assert all(b < a for a, b in zip(errors, errors[1:])), errors
    assert errors[-1] < 0.05 * errors[0]


@pytest.mark.parametrize("dataset", DATASETS)
def test_first_hit_position_error_shrinks_with_the_sample_distance(report, dataset):
    # the first sample at or past the crossing is on average half a step after it
    _, _, rows = report
    pe = {float(r["sample_distance"]): float(r["position_error"]) for r in rows
          if r["dataset"] == dataset and r["method"] == "first"}
    assert 0.0 < pe[0.005] < pe[0.4] / 5


def test_the_table_text_has_a_line_per_row(report):
    _, _, rows = report
    parsed = [{**r, "sample_distance": float(r["sample_distance"]),
               "seconds": float(r["seconds"]), "samples": int(r["samples"]),
               "rmse": float(r["rmse"]), "max_error": float(r["max_error"])} for r in rows]
    text = accuracy.table_text(parsed)
    assert len(text.splitlines()) == len(rows) + 2


def test_the_preintegration_study_runs_and_gives_a_verdict_per_dataset():
    """tools/preintegration_study.py backs the README's pre-integration table: keep it
    running (its quick version, about 10 s)."""
    import os
    import subprocess
    import sys
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    out = subprocess.run([sys.executable, str(root / "tools" / "preintegration_study.py"),
                          "--quick"], capture_output=True, text=True, timeout=300,
                         env={**os.environ, "PYTHONPATH": str(root)})
    assert out.returncode == 0, out.stderr
    verdicts = [line for line in out.stdout.splitlines() if " at 0.02: " in line]
    assert len(verdicts) == 3 * 5      # datasets x methods
    assert all(("goal met" in v) or ("too large" in v) for v in verdicts)
