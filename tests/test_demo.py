"""``make demo`` (scripts/demo.py): both tasks, every registered law and the shipped
residuals, with the id each model was trained on and the next commands."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import load_script

demo = load_script("scripts/demo.py")


@pytest.fixture(scope="module")
def table():
    return demo.run(n_episodes=2, seed=1000)


def test_both_tasks_every_law_and_both_shipped_residuals(table):
    assert list(table) == ["ideal", "realistic"]
    for rows in table.values():
        names = [r["name"] for r in rows]
        assert names[:5] == ["PID", "AFC", "AFCAIL", "CTC", "ADRC"]
        assert [r["trained_on"] for r in rows[-3:]] == [
            "RRR3TrackAFCAIL-v0", "RRR3TrackAFCAILRealistic-v0", "RRR3TrackAFCRealistic-v0"
        ]  # fmt: skip
        assert all(r["rms_mm"].shape == (2,) and r["failures"] == 0 for r in rows)


def test_numbers_are_the_tasks_own(table):
    ideal = {r["name"]: r["rms_mm"] for r in table["ideal"]}
    real = {r["name"]: r["rms_mm"] for r in table["realistic"]}
    # the ideal task is deterministic per policy (the paper's scenario): no spread; PID as
    # the paper's prototype measured it
    assert np.ptp(ideal["PID"]) == 0.0 and ideal["PID"][0] == pytest.approx(14.9, abs=0.1)
    # the realistic task draws a robot per episode: the episodes differ
    assert np.ptp(real["AFC"]) > 0.0


def test_report_names_ids_spread_and_next_steps(table, capsys, monkeypatch):
    text = demo.report(table, 2, 1000)
    assert "RRR3TrackAFCAILRealistic-v0" in text and " ± " in text
    assert text.count("PPO residual on AFCAIL") == 4 and text.count("PPO residual on AFC ") == 2
    monkeypatch.setattr(demo, "run", lambda n, seed: table)  # the table above, not again
    demo.main(["--episodes", "2"])
    out = capsys.readouterr().out
    assert "next:" in out and "make test" in out


def test_bad_episode_count_names_the_option(capsys):
    with pytest.raises(SystemExit):
        demo.main(["--episodes", "0"])
    assert "--episodes must be >= 1" in capsys.readouterr().err
