"""Report layer: quick runs marked as not comparable, missing values named, not 'nan'."""

import math

from stagectl.report import (QUICK_NOTE, ExperimentResult, Row, format_table, mark_quick,
                             markdown_report)


def _result():
    return ExperimentResult("demo", "Demo", rows=[
        Row("X settling", 63.0, 57.0, "ms", "<= 75", True),
        Row("calibrated mass", None, 0.215, "kg"),
        Row("Y settling", 64.0, math.nan, "ms", "<= 75", False, "not settled within 250 ms")])


def test_quick_rows_lose_their_verdict_and_say_why():
    res = mark_quick(_result())
    assert res.quick
    assert [r.met for r in res.rows] == [None, None, None]
    assert res.rows[0].note == QUICK_NOTE
    assert res.rows[1].note == ""                      # no paper value: nothing to compare
    assert res.rows[2].note == QUICK_NOTE + "; not settled within 250 ms"
    mark_quick(res)                                    # idempotent
    assert res.rows[0].note.count(QUICK_NOTE) == 1
    md = markdown_report([res])
    assert "**Quick mode**: 2 rows" in md


def test_full_run_keeps_verdicts_and_never_prints_nan():
    res = _result()
    text = format_table(res.rows)
    assert "nan" not in text and "no value (see note)" in text
    assert "NO" in text and "yes" in text
    assert "Quick mode" not in markdown_report([res])



def test_reproduce_prints_why_an_experiment_was_skipped():
    # a core install runs the FEA experiment as "skipped" (no rows): the console says why,
    # as the report does; an experiment with rows prints its table without its notes
    from stagectl.cli.reproduce import console_text

    skipped = ExperimentResult("flexure_fea", "FEA check", [], notes="skipped: needs gmsh")
    ran = ExperimentResult("rrr", "3RRR", [Row("ratio", 1.0, 1.01, "1", "within 5 %", True)],
                           notes="long prose")
    text = console_text([skipped, ran])
    assert "== FEA check" in text and "skipped: needs gmsh" in text
    assert "ratio" in text and "long prose" not in text
