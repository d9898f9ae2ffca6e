"""The per-stage cost report (wildsmoke.suite.cost): figures from the stage logs' usage lines, a table and a chart."""

import numpy as np

from wildsmoke.io.runlog import USAGE, logged_usage
from wildsmoke.suite.cost import chart, cores_busy, markdown, totals

MACHINE = "AMD EPYC, 2 cores, no GPU"


def usage(s, cpu_s, mib, threads=1):
    return {"s": s, "cpu_s": cpu_s, "threads": threads, "max_rss_mib": mib, "machine": MACHINE}


def test_a_usage_line_reads_back_with_its_threads_and_machine(tmp_path):
    log = tmp_path / "stage.log"
    log.write_text("2026-12-22 progress 10%\n" + "2026-12-22 wildsmoke.x " + USAGE % (12.5, 20.25, 2, 812.0, MACHINE) + "\n")
    assert logged_usage(log) == usage(12.5, 20.25, 812.0, threads=2)
    (tmp_path / "cached.log").write_text("")  # a result from the between-workflow cache leaves its log empty
    assert logged_usage(tmp_path / "cached.log") is None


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
    assert "| dehaze | from the cache |" in table
    assert "| **total** | 40.0 | 100% | 66.0 | 1.65 | – | 1200 |" in table
    assert MACHINE in table and "abc1234" in table


def test_the_chart_is_an_image_even_with_nothing_run():
    for stages in ({"masks": usage(10.0, 9.0, 500.0), "visual": usage(30.0, 57.0, 1200.0)}, {"dehaze": None}, {}):
        image = chart("toy", stages)
        assert image.ndim == 3 and image.shape[2] == 3 and np.isfinite(image).all()
        assert 0.0 <= image.min() and image.max() <= 1.0
    drawn = chart("toy", {"masks": usage(10.0, 9.0, 500.0)})
    assert (drawn < 0.99).any()  # something was drawn besides the white
