"""The evaluation report says what it counts: NMAC and the baseline defined in its header, the
ownship's NMAC and any-pair NMAC on separate rows when there are more than two aircraft, and
no non-zero count printed as 0.00 % (or a count short of all as 100.00 %)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from acas_marl.cli import main
from acas_marl.evaluation.report import BASELINE, pct


@pytest.mark.parametrize(
    ("count", "n", "text"),
    [(0, 10, "0.00 %"), (1, 100_000, "0.001 %"), (99_999, 100_000, "99.999 %"),
     (228, 1000, "22.80 %"), (1000, 1000, "100.00 %"), (1, 10**9, "0.0000001 %")],
)
def test_pct_never_hides_a_count(count: int, n: int, text: str) -> None:
    assert pct(count, n) == text


def test_two_intruders_report_separates_ownship_and_any_pair_nmac(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "ev"
    rc = main(["evaluate", "--policy", "baseline", "--scenario", "two_intruders", "--episodes",
               "300", "--no-progress", "--trajectories", "0", "--out", str(out)])
    assert rc == 0
    text = capsys.readouterr().out
    lines = text.splitlines()
    assert lines[1] == f"baseline: {BASELINE}"
    assert "NMAC: two aircraft closer than the sum of their collision radii (19.2 m)" in lines[2]
    own = [ln for ln in lines if ln.startswith("P(NMAC of ownship)")]
    pair = [ln for ln in lines if ln.startswith("P(NMAC, any pair)")]
    assert len(own) == 1 and len(pair) == 1
    s = json.loads((out / "summary.json").read_text())["baseline"]
    # the ownship's NMACs are its collisions; traffic-traffic NMACs count only for any pair
    assert s["nmac_primary"] == s["outcomes"]["collision"]
    assert s["nmac"] > s["nmac_primary"]
    assert f"{100 * s['p_nmac_primary']:.4g} %" in own[0]
    assert f"{100 * s['p_nmac']:.4g} %" in pair[0]


def test_single_intruder_report_has_one_nmac_row(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["evaluate", "--policy", "baseline", "--episodes", "50", "--no-progress",
                 "--trajectories", "0"]) == 0
    text = capsys.readouterr().out
    assert "P(NMAC of" not in text and "any pair" not in text
    assert sum(ln.startswith("P(NMAC)") for ln in text.splitlines()) == 1
