"""ISO 230-2 accuracy and repeatability (stagectl.metrics.iso230) against a
hand-computed table, invariants on random data, CSV input and bad input."""

import math

import numpy as np
import pytest

from stagectl.errors import DataFileError, StagectlInputError
from stagectl.metrics.iso230 import SCALAR_KEYS, iso230_2, read_iso230_csv

UM = 1e-6
# Deviations in um, 3 targets x 3 runs each way (hand-computed below).
HAND = {
    (0.0, "+"): [1, 2, 3], (0.0, "-"): [-1, 0, 1],        # mean 2, s 1  | mean 0, s 1
    (2e-3, "+"): [0, 0, 3], (2e-3, "-"): [2, 2, 2],       # mean 1, s sqrt 3 | mean 2, s 0
    (4e-3, "+"): [-2, -1, 0], (4e-3, "-"): [-4, -2, 0],   # mean -1, s 1 | mean -2, s 2
}
S3 = math.sqrt(3.0)
# (figure, hand-computed value in um); DESIGN.md section 5 formulas
EXPECTED = [
    ("B", 2.0),                          # B_i = 2, -1, 1
    ("R_up", 4 * S3),                    # 4 s_up max at target 2
    ("R_down", 8.0),                     # 4 * 2 at target 3
    ("R", 8.0),                          # R_i = 6, 4 sqrt 3, max(2 + 4 + 1, 4, 8) = 8
    ("E_up", 3.0),                       # 2 - (-1)
    ("E_down", 4.0),                     # 2 - (-2)
    ("E", 4.0),
    ("M", 3.0),                          # x_i = 1, 1.5, -1.5
    ("A_up", 1 + 2 * S3 + 3.0),          # max(4, 1 + 2 sqrt 3, 1) - min(0, 1 - 2 sqrt 3, -3)
    ("A_down", 8.0),                     # 2 - (-6)
    ("A", 1 + 2 * S3 + 6.0),             # 4.464 - (-6)
]


def _table(dev_um=HAND):
    target, direction, run, measured = [], [], [], []
    for (P, d), devs in dev_um.items():
        for j, x in enumerate(devs, start=1):
            target.append(P)
            direction.append(d)
            run.append(j)
            measured.append(P + x * UM)
    return target, direction, run, measured


@pytest.mark.parametrize("key, value_um", EXPECTED, ids=[e[0] for e in EXPECTED])
def test_hand_computed(key, value_um):
    res = iso230_2(*_table())
    assert getattr(res, key) == pytest.approx(value_um * UM, rel=1e-9, abs=1e-15)


def test_per_target_table():
    res = iso230_2(*_table())
    assert res.targets.tolist() == [0.0, 2e-3, 4e-3]
    # the per-target values of the comments on HAND and EXPECTED
    per_target = {
        "mean_up": [2, 1, -1], "mean_down": [0, 2, -2],
        "std_up": [1, S3, 1], "std_down": [1, 0, 2],
        "reversal": [2, -1, 1],                                  # B_i
        "repeat_up": [4, 4 * S3, 4], "repeat_down": [4, 0, 8],   # 4 s_i
        # R_i = max(2 s_up + 2 s_down + |B_i|, R_up, R_down)
        "repeat": [6, max(2 * S3 + 1, 4 * S3), max(2 + 4 + 1, 4, 8)],
    }
    for key, want in per_target.items():
        assert getattr(res, key) / UM == pytest.approx(want, rel=1e-9, abs=1e-9), key
    assert res.n_up.tolist() == [3, 3, 3] and res.n_down.tolist() == [3, 3, 3]


# A table where the reversal |B_i| sets R (a stage with backlash larger than its scatter):
# deviations in um, 2 targets x 4 runs each way, hand-computed below.
BACKLASH = {
    (0.0, "+"): [5, 6, 5, 6], (0.0, "-"): [-5, -6, -5, -6],     # mean 5.5 | -5.5
    (1e-3, "+"): [3, 3, 4, 2], (1e-3, "-"): [-1, -1, -1, -1],   # mean 3, | mean -1, s 0
}
S4 = math.sqrt(1.0 / 3.0)                  # s of [5, 6, 5, 6]: sqrt(4 * 0.25 / 3)
S_2 = math.sqrt(2.0 / 3.0)                 # s of [3, 3, 4, 2]: sqrt(2 / 3)


def test_reversal_sets_repeatability():
    res = iso230_2(*_table(BACKLASH))
    assert res.reversal / UM == pytest.approx([11.0, 4.0], rel=1e-12)
    assert res.std_up / UM == pytest.approx([S4, S_2], rel=1e-12, abs=0)
    assert res.std_down / UM == pytest.approx([S4, 0.0], rel=1e-12, abs=1e-12)
    # R_i = 2 s_up + 2 s_down + |B_i| (the 4 s terms are smaller): 4 S4 + 11 and 2 S_2 + 4
    want_R = [4 * S4 + 11.0, 2 * S_2 + 4.0]
    assert res.repeat / UM == pytest.approx(want_R, rel=1e-12)
    assert res.R / UM == pytest.approx(4 * S4 + 11.0, rel=1e-12)
    assert res.R_up / UM == pytest.approx(4 * S_2, rel=1e-12)
    assert res.R_down / UM == pytest.approx(4 * S4, rel=1e-12)
    assert res.B / UM == pytest.approx(11.0, rel=1e-12)
    # E: means 5.5, 3 (up), -5.5, -1 (down); M: x_i = 0, 1
    assert (res.E / UM, res.E_up / UM, res.E_down / UM, res.M / UM) == pytest.approx(
        (11.0, 2.5, 4.5, 1.0), rel=1e-12)
    # A_down: max(-5.5 + 2 S4, -1) - min(-5.5 - 2 S4, -1) = -1 + 5.5 + 2 S4
    assert res.A_down / UM == pytest.approx(4.5 + 2 * S4, rel=1e-12)
    assert res.A / UM == pytest.approx(5.5 + 2 * S4 + 5.5 + 2 * S4, rel=1e-12)


def test_csv_matches_arrays(tmp_path):
    target, direction, run, measured = _table()
    rows = ["run,direction,target,measured"] + [f"{r},{d},{t!r},{m!r}" for t, d, r, m in
                                                 zip(target, direction, run, measured)]
    f = tmp_path / "iso.csv"
    f.write_text("\n".join(rows) + "\n")
    a, b = read_iso230_csv(f), iso230_2(target, direction, run, measured)
    for k in SCALAR_KEYS:
        assert getattr(a, k) == pytest.approx(getattr(b, k), rel=1e-12, abs=0)


@pytest.mark.parametrize("seed", range(20))
def test_invariants_random(seed):
    rng = np.random.default_rng(seed)
    m, n = rng.integers(2, 9), rng.integers(2, 7)
    P = np.sort(rng.uniform(0, 0.05, m))
    target, direction, run, measured = [], [], [], []
    bias = rng.normal(0, 2e-6, m)
    flip = rng.choice([-1.0, 1.0], m)          # reversal either way: B_i of either sign
    for i in range(m):
        for d, rev in (("+", flip[i] * 1e-6), ("-", -flip[i] * 1e-6)):
            for j in range(n):
                target.append(P[i])
                direction.append(d)
                run.append(j)
                measured.append(P[i] + bias[i] + rev * rng.uniform(0, 2) + rng.normal(0, 1e-6))
    r = iso230_2(target, direction, run, measured)
    # the scalars from the per-target table (ISO 230-2 section 2, written out again)
    mu, md, su, sd = r.mean_up, r.mean_down, r.std_up, r.std_down
    both = np.concatenate([mu, md])
    for key, want in (("E", both.max() - both.min()), ("E_up", np.ptp(mu)), ("E_down", np.ptp(md)),
                      ("M", np.ptp((mu + md) / 2)), ("B", np.max(np.abs(mu - md))),
                      ("R_up", 4 * su.max()), ("R_down", 4 * sd.max()),
                      ("R", np.max(np.maximum(2 * su + 2 * sd + np.abs(mu - md),
                                              4 * np.maximum(su, sd)))),
                      ("A", max(np.max(mu + 2 * su), np.max(md + 2 * sd))
                       - min(np.min(mu - 2 * su), np.min(md - 2 * sd))),
                      ("A_up", np.max(mu + 2 * su) - np.min(mu - 2 * su)),
                      ("A_down", np.max(md + 2 * sd) - np.min(md - 2 * sd))):
        assert getattr(r, key) == pytest.approx(want, rel=1e-12, abs=0), key
    eps = 1e-18
    assert r.E + eps >= r.E_up and r.E + eps >= r.E_down
    assert r.A + eps >= r.A_up and r.A + eps >= r.A_down
    assert r.R + eps >= r.R_up and r.R + eps >= r.R_down
    assert r.M <= r.E + eps
    assert r.A + eps >= r.E                  # the +-2s bands contain the means


def test_fewer_than_two_runs_rejected():
    dev = dict(HAND)
    dev[(2e-3, "-")] = [2]
    with pytest.raises(StagectlInputError, match="at least 2 runs per direction.*has 1 in direction -"):
        iso230_2(*_table(dev))


def test_missing_direction_rejected():
    dev = {k: v for k, v in HAND.items() if k != (4e-3, "+")}
    with pytest.raises(StagectlInputError, match="has 0 in direction \\+"):
        iso230_2(*_table(dev))


def test_duplicate_run_rejected():
    t, d, r, m = _table()
    r[1] = r[0]
    with pytest.raises(StagectlInputError, match="appears twice"):
        iso230_2(t, d, r, m)


def test_nan_rejected():
    t, d, r, m = _table()
    m[3] = float("nan")
    with pytest.raises(StagectlInputError, match="NaN"):
        iso230_2(t, d, r, m)


@pytest.mark.parametrize("text, match", [
    ("target,direction,run\n0,+,1\n", "missing measured"),
    ("target,direction,run,measured\n0,up,1,0\n", "row 2, column 'direction'"),
    ("target,direction,run,measured\n0,+,1,x\n", "row 2, column 'measured'.*not a number"),
    ("target,direction,run,measured\n0,+,1,nan\n", "non-finite"),
    ("target,direction,run,measured\n", "no data rows"),
    ("target,direction,run,measured\n0,+,1,0\n0,+,2,0\n0,-,1,0\n", "at least 2 runs"),
])
def test_bad_csv(tmp_path, text, match):
    f = tmp_path / "bad.csv"
    f.write_text(text)
    with pytest.raises(DataFileError, match=match):
        read_iso230_csv(f)


def test_missing_file(tmp_path):
    with pytest.raises(DataFileError, match="file not found"):
        read_iso230_csv(tmp_path / "nope.csv")
