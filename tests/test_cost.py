"""The per-stage cost report (wildsmoke.suite.cost) and how it grows (wildsmoke.suite.scaling)."""

import math
import os
import subprocess
import sys
import time

import numpy as np
import pytest

from tests.conftest import REPO
from wildsmoke.io.runlog import USAGE, logged_usage
from wildsmoke.suite.cost import chart, cores_busy, markdown, totals
from wildsmoke.suite.scaling import chart as scaling_chart
from wildsmoke.suite.scaling import exponent, growth
from wildsmoke.suite.scaling import markdown as scaling_markdown

MACHINE = "AMD EPYC, 2 cores, no GPU"


def usage(s, cpu_s, mib, threads=1):
    return {"s": s, "cpu_s": cpu_s, "threads": threads, "max_rss_mib": mib, "machine": MACHINE}


def test_a_usage_line_reads_back_with_its_threads_and_machine(tmp_path):
    log = tmp_path / "stage.log"
    log.write_text("2026-12-22 progress 10%\n" + "2026-12-22 wildsmoke.x " + USAGE % (12.5, 20.25, 2, 812.0, MACHINE) + "\n")
    assert logged_usage(log) == usage(12.5, 20.25, 812.0, threads=2)
    (tmp_path / "cached.log").write_text("")  # a result from the between-workflow cache leaves its log empty
    assert logged_usage(tmp_path / "cached.log") is None


def test_the_logged_wall_time_counts_from_the_process_start(tmp_path):
    """Imports (torch: seconds) count in the CPU time, so they count in the wall time too."""
    log = tmp_path / "stage.log"
    script = "import sys, time; time.sleep(1.0); from wildsmoke.io.runlog import start; start(sys.argv[1], 'stage')"
    began = time.perf_counter()
    subprocess.run([sys.executable, "-c", script, str(log)], env=dict(os.environ, PYTHONPATH=str(REPO)), check=True)
    elapsed = time.perf_counter() - began
    found = logged_usage(log)
    assert 1.0 <= found["s"] <= elapsed  # the sleep before start() counts; no more than the process lived


def test_totals_add_the_stages_that_ran_and_take_the_largest_peak():
    stages = {"masks": usage(10.0, 9.0, 500.0), "dehaze": None, "visual": usage(30.0, 55.0, 1200.0, threads=2)}
    assert totals(stages) == {"s": 40.0, "cpu_s": 64.0, "max_rss_mib": 1200.0}
    assert totals({"dehaze": None}) == {"s": 0.0, "cpu_s": 0.0, "max_rss_mib": 0.0}


def test_a_stage_that_took_no_time_keeps_no_core_busy():
    assert cores_busy(usage(0.0, 0.0, 1.0)) == 0.0
    assert cores_busy(usage(10.0, 19.0, 1.0)) == 1.9


def test_the_table_has_a_row_per_stage_in_order_and_names_the_machine():
    stages = {"masks": usage(10.0, 9.0, 500.0), "dehaze": None, "visual": usage(30.0, 57.0, 1200.0, threads=2)}
    table = markdown("toy", stages, {"commit": "abc1234"})
    rows = [line for line in table.splitlines() if line.startswith("| ") and not line.startswith("| stage")]
    assert [row.split(" | ")[0][2:] for row in rows] == ["masks", "dehaze", "visual", "**total**"]
    assert "| visual | 30.0 | 75% | 57.0 | 1.90 | 2 | 1200 |" in table
    assert "| dehaze | no usage logged (from the cache, or the log is gone) |" in table
    assert "| **total** | 40.0 | 100% | 66.0 | 1.65 | – | 1200 |" in table
    assert MACHINE in table and "abc1234" in table


def test_the_chart_is_an_image_even_with_nothing_run():
    for stages in ({"masks": usage(10.0, 9.0, 500.0), "visual": usage(30.0, 57.0, 1200.0)}, {"dehaze": None}, {}):
        image = chart("toy", stages)
        assert image.ndim == 3 and image.shape[2] == 3 and np.isfinite(image).all()
        assert 0.0 <= image.min() and image.max() <= 1.0
    drawn = chart("toy", {"masks": usage(10.0, 9.0, 500.0)})
    assert (drawn < 0.99).any()  # something was drawn besides the white


def power_law_points():
    """Five scenes like bench/scaling.yaml's: masks ~ frames^1 size^2, visual ~ frames^1.5; peak MiB ~ size^2."""
    points = []
    for frames, size in ((64, 128), (135, 128), (270, 128), (64, 256), (64, 512)):
        stages = {
            "masks": usage(0.01 * frames * (size / 128) ** 2, 1.0, 100.0 * (size / 128) ** 2),
            "visual": usage(0.5 * frames**1.5, 1.0, 400.0),
            "dehaze": None if frames == 135 else usage(5.0, 5.0, 50.0),  # from the cache once: left out
        }
        points.append({"frames": frames, "size": size, "stages": stages})
    return points


def test_growth_recovers_the_exponents_of_known_power_laws():
    report = growth(power_law_points())
    frames, size = report["frames"], report["size"]
    assert frames["fixed"] == 128 and frames["x"] == [64, 135, 270]
    assert size["fixed"] == 64 and size["x"] == [128, 256, 512]
    assert frames["stages"]["masks"]["time_exponent"] == pytest.approx(1.0)
    assert frames["stages"]["visual"]["time_exponent"] == pytest.approx(1.5)
    assert size["stages"]["masks"]["time_exponent"] == pytest.approx(2.0)
    assert size["stages"]["masks"]["memory_exponent"] == pytest.approx(2.0)
    assert size["stages"]["visual"]["time_exponent"] == pytest.approx(0.0, abs=1e-9)
    assert "dehaze" not in frames["stages"] and "dehaze" in size["stages"]
    assert frames["stages"]["total"]["s"][0] == pytest.approx(0.01 * 64 + 0.5 * 64**1.5)  # the stages compared only
    assert size["stages"]["total"]["s"][0] == pytest.approx(0.01 * 64 + 0.5 * 64**1.5 + 5.0)


def test_growth_needs_two_sizes_and_survives_zero_costs():
    single = [{"frames": 64, "size": 128, "stages": {"masks": usage(1.0, 1.0, 10.0)}}]
    assert growth(single) == {}
    assert "No axis" in scaling_markdown({}, {}) and np.isfinite(scaling_chart({})).all()
    zero = [{"frames": f, "size": 128, "stages": {"masks": usage(0.0, 0.0, 0.0)}} for f in (8, 16)]
    found = growth(zero)["frames"]["stages"]["masks"]
    assert found["time_exponent"] == pytest.approx(0.0) and math.isfinite(found["memory_exponent"])


def test_the_scaling_table_and_chart():
    report = growth(power_law_points())
    table = scaling_markdown(report, {"commit": "abc1234"})
    assert "## Against frames (long side px 128)" in table and "## Against long side px (frames 64)" in table
    assert "| visual | 256.0 | 784.3 | 2218.3 | 1.50 | 400 | 0.00 |" in table
    image = scaling_chart(report)
    assert image.shape[2] == 3 and np.isfinite(image).all() and (image < 0.99).any()
    assert "-0.00" not in table  # a flat cost reads 0.00
    assert math.isnan(exponent([1.0, 1.0], [2.0, 3.0]))  # one x: no slope


def _point(name, base, point, seconds, novel, future=None, cached=(), keys=None):
    stages = {s: None if s in cached else {"s": t, "cpu_s": t, "threads": 1, "max_rss_mib": 100.0, "machine": "m"}
              for s, t in seconds.items()}  # fmt: skip
    metrics = {"novel_view": {"psnr": novel, "ssim": 0.9}, "future_novel_view": {"psnr": future or novel - 1, "ssim": 0.8}}
    keys = {s: "k" for s in seconds} if keys is None else keys
    return {"name": name, "base": base, "point": point, "stages": stages, "metrics": metrics, "keys": keys}


def test_tradeoff_times_the_stages_to_the_asset_borrows_cached_ones_and_finds_the_front():
    from wildsmoke.suite.tradeoff import chart as tradeoff_chart
    from wildsmoke.suite.tradeoff import csv_text, pareto, tradeoff_rows
    from wildsmoke.suite.tradeoff import markdown as tradeoff_markdown

    base = {"ingest": 10.0, "visual": 100.0, "simulate_wind": 500.0, "export": 5.0, "evaluate": 7.0}
    changed = {"ingest": "k", **{s: "other" for s in ("visual", "simulate_wind", "export", "evaluate")}}  # visual differs
    points = [
        _point("a", "a", "default", base, 30.0, cached=("ingest",)),  # the cache served ingest: a-slow ran it first
        _point("a-fast", "a", "fast", {**base, "visual": 20.0}, 29.0, cached=("ingest",), keys=changed),
        _point("a-slow", "a", "slow", {**base, "visual": 300.0, "ingest": 12.0}, 28.0, keys=changed),  # off the front
        _point("b", "b", "default", base, 20.0),
        _point("b-best", "b", "best", {**base, "visual": 400.0}, 22.0),
    ]
    rows = {r["name"]: r for r in tradeoff_rows(points)}
    assert rows["a"]["seconds"] == 117.0  # simulation and evaluation left out; ingest timed by a-slow's run
    assert rows["a-fast"]["seconds"] == 37.0 and rows["a-fast"]["borrowed"] == ["ingest from a-slow"]
    assert rows["a-fast"]["time_vs_default"] == pytest.approx(37 / 117) and rows["a-fast"]["novel_vs_default_db"] == -1.0
    front = {n for n, r in rows.items() if r["front"]}
    assert front == {"a", "a-fast", "b", "b-best"}  # each base its own front: b's 20 dB does not lose to a's 30
    assert pareto(list(rows.values()), "future_novel_view") == front
    lines = csv_text(list(rows.values())).splitlines()
    assert lines[0].startswith("base,point,seconds") and len(lines) == 6
    table = tradeoff_markdown(list(rows.values()), {n: {} for n in rows}, {"commit": "abc"})
    assert "## a" in table and "## b" in table and "a-fast (ingest from a-slow)" in table
    image = tradeoff_chart(list(rows.values()))
    assert image.ndim == 3 and np.isfinite(image).all() and 0 <= image.min() and image.max() <= 1
    assert tradeoff_chart(list(rows.values())[:1]).shape == image.shape  # one point: no division by a zero span
    with pytest.raises(ValueError, match="no points"):
        tradeoff_rows([])
    with pytest.raises(ValueError, match="stage visual of c"):
        tradeoff_rows([_point("c", "c", "default", base, 1.0, cached=("visual",))])
    with pytest.raises(ValueError, match="stage visual of c-x"):  # another key: not the same job
        other = _point("c-x", "c", "x", base, 1.0, cached=("visual",), keys=changed)
        tradeoff_rows([_point("c", "c", "default", base, 1.0), other])
