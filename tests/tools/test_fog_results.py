"""tools/fog_results.py: the lab comparison computed as the paper computes it, (FE − AS)/AS."""

from __future__ import annotations

import pytest

from tools.fog_results import PAPER_LAB, PAPER_LAB_SAVING, lab


def _mean(text: str) -> float:
    return float(text.split("±")[0])


def test_the_paper_s_percentages_are_forward_explore_s_extra_travel_over_adaptive_switch_s():
    for layout, saving in PAPER_LAB_SAVING.items():
        a = _mean(PAPER_LAB[layout]["adaptive-switch"][0])
        f = _mean(PAPER_LAB[layout]["forward-explore"][0])
        assert 100 * (f - a) / a == pytest.approx(saving, abs=0.01)
        assert 100 * (f - a) / f != pytest.approx(saving, abs=1.0)  # not the other formula


def _group(d_m: float) -> dict:
    stat = {"mean": d_m, "sd": 1.0}
    return {
        "n": 20,
        "n_all_classified": 20,
        "metrics": {"D_m": stat, "features_correct": stat, "eta_B": stat},
    }


def test_our_lab_line_uses_the_paper_s_formula_and_gives_the_other_beside_it():
    groups = {
        (f"lab-{i}", s): _group(d)
        for i in (1, 2, 3)
        for s, d in (("adaptive-switch", 10.0), ("forward-explore", 15.0))
    }
    bench = {"command": ["treasurehunt", "bench", "--preset", "lab"], "seeds": [0, 19], "episodes": 120}
    line = lab(groups, bench)[-1]
    assert (
        "layout 1: +50.0 % (paper +30.3 %; as a share of ForwardExplore's path, (FE − AS)/FE: +33.3 %)"
        in line
    )
