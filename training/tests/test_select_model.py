"""The selection rule (tools/select_model.py): lowest mean validation ratio wins, unless the samples got worse
calibrated where the data measure motion; I-80's cross-track NLL (smoothed lane centres) is not guarded."""
import json

import pytest

from tools.select_model import choose, load_validation, main


def write_run(directory, run, ratio, along=(1.0, 3.0), us_cross=(0.4, 1.8), i80_cross=(5.0, 12.0)):
    """Writes the two validation files of one run: every horizon at `ratio`, NLLs at 1 s and 5 s as given."""
    def horizons(pair):
        return [pair[0], pair[0], pair[0], pair[0], pair[1]]
    for s, cross in (("us101t", us_cross), ("i80t", i80_cross)):
        ev = {"protocol": {"rmse_ratio_to_cv": [[ratio, ratio - 0.05, ratio + 0.05]] * 5,
                           "calibration": {"nll_along": {"mean": horizons(along), "median": horizons(along)},
                                           "nll_cross": {"mean": horizons(cross), "median": horizons(cross)}}}}
        (directory / f"{run}_{s}-val_ddim20.json").write_text(json.dumps(ev))


def evals(directory, *runs):
    return {r: load_validation(str(directory), r, "ddim20") for r in runs}


def test_the_lower_ratio_wins_when_calibration_holds(tmp_path):
    write_run(tmp_path, "shipped", 0.832)
    write_run(tmp_path, "better", 0.829, along=(1.05, 3.05))  # within 0.1 nats
    write_run(tmp_path, "worse", 0.840)
    assert choose(evals(tmp_path, "shipped", "better", "worse"), "shipped", 0.1) == "better"


def test_a_guarded_nll_rise_disqualifies_a_better_ratio(tmp_path):
    write_run(tmp_path, "shipped", 0.832)
    write_run(tmp_path, "overconfident", 0.820, along=(1.0, 3.2))  # along-track 5 s NLL up 0.2 nats
    write_run(tmp_path, "us_cross", 0.821, us_cross=(0.6, 1.8))    # US-101 cross-track 1 s up 0.2
    write_run(tmp_path, "fine", 0.829)
    assert choose(evals(tmp_path, "shipped", "overconfident", "us_cross", "fine"), "shipped", 0.1) == "fine"
    assert choose(evals(tmp_path, "shipped", "overconfident", "us_cross"), "shipped", 0.1) == "shipped"


def test_i80_cross_track_nll_is_not_guarded(tmp_path):
    write_run(tmp_path, "shipped", 0.832)
    write_run(tmp_path, "tighter_lanes", 0.829, i80_cross=(8.0, 20.0))
    assert choose(evals(tmp_path, "shipped", "tighter_lanes"), "shipped", 0.1) == "tighter_lanes"


def test_results_without_calibration_are_refused(tmp_path, capsys):
    write_run(tmp_path, "shipped", 0.832)
    (tmp_path / "old_us101t-val_ddim20.json").write_text(json.dumps({"protocol": {"rmse_ratio_to_cv": []}}))
    (tmp_path / "old_i80t-val_ddim20.json").write_text(json.dumps({"protocol": {"rmse_ratio_to_cv": []}}))
    with pytest.raises(SystemExit, match="no calibration block"):
        main(["--reference", "shipped", "--results", str(tmp_path), "old"])
    main(["--reference", "shipped", "--results", str(tmp_path), "shipped"])
    assert "choice: shipped" in capsys.readouterr().out
