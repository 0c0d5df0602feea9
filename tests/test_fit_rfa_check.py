"""``ersa fit-rfa --section``: the fit's own flutter check beside its errors (issue 19,
item 4), on the issue's 28 m deck (tests/test_aero_model.py builds it, with an independent
flutter determinant)."""

from __future__ import annotations

import json

import pytest
from test_aero_model import deck_pk, deck_table, independent_flutter, write_deck

from ersa.cli import main


@pytest.mark.parametrize("lags", [2, 4])
def test_fit_rfa_prints_the_fits_flutter_check(tmp_path, capsys, lags):
    path = write_deck(tmp_path, damper=False)
    argv = ["fit-rfa", str(tmp_path / "deck.csv"), "--section", path, "--lags", str(lags)]
    assert main([*argv, "--json"]) == 0
    check = json.loads(capsys.readouterr().out)["flutter_check"]
    pk = deck_pk()
    u_det, _ = independent_flutter(deck_table(), (pk.v_crit, pk.frequency_hz))
    # p-k on the raw table is the independent determinant's speed (0.5 %: PCHIP against
    # p-k's own interpolation of the 10 points)
    assert check["pk"]["v_crit"] == pytest.approx(u_det, rel=0.005)
    fit_v = check["fit"]["v_crit"]
    if check["accepted"]:  # within 0.5 % of p-k, so within 1 % of the determinant
        assert fit_v == pytest.approx(u_det, rel=0.01)
    else:  # rejected: it misses p-k's speed by more than the rule, or a mode's frequency or
        # damping (the line names the mode), and the text says why
        assert fit_v is None or abs(fit_v - check["pk"]["v_crit"]) > \
            0.005 * check["pk"]["v_crit"] or check["problem"].startswith("mode ")
        assert check["problem"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "flutter check on" in text
    assert ("accepted" in text) == check["accepted"]
    assert ("REJECTED" in text) == (not check["accepted"])
