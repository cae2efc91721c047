"""The evaluation's journal: episodes survive a kill (a torn last line is dropped), a resume
must match the settings, and an unfinished evaluation is never overwritten by a new one."""

from __future__ import annotations

import pytest

from sim_bridge.eval_journal import JOURNAL, EvalJournal, JournalError, remove_journal

HEADER = {"protocol": {"tasks": ["push_button_light"], "episodes": 2}, "models": {"gravmad": {"checkpoint": "m"}}}
EPISODE = {"task": "push_button_light", "success": True, "steps": 2}


def test_episodes_survive_a_kill_mid_write_and_resume(tmp_path):
    journal = EvalJournal(tmp_path, HEADER, resume=False)
    journal.record("gravmad", ("push_button_light", 0, 10000), EPISODE)
    journal.record("gravmad", ("push_button_light", 1, 10001), EPISODE)
    with open(tmp_path / JOURNAL, "a") as f:
        f.write('{"model": "gravmad", "task": "push_but')  # killed while writing the third
    again = EvalJournal(tmp_path, HEADER, resume=True)
    assert set(again.episodes("gravmad")) == {("push_button_light", 0, 10000), ("push_button_light", 1, 10001)}
    assert again.episodes("other") == {}
    again.record("gravmad", ("push_button_light", 0, 20000), EPISODE)
    assert len(EvalJournal(tmp_path, HEADER, resume=True).episodes("gravmad")) == 3


def test_an_unfinished_evaluation_is_resumed_only_with_the_same_settings(tmp_path):
    EvalJournal(tmp_path, HEADER, resume=False).record("gravmad", ("push_button_light", 0, 10000), EPISODE)
    with pytest.raises(JournalError, match="--resume"):
        EvalJournal(tmp_path, HEADER, resume=False)
    with pytest.raises(JournalError, match="other settings"):
        EvalJournal(tmp_path, {**HEADER, "protocol": {"tasks": ["push_button_light"], "episodes": 3}}, resume=True)
    assert len(EvalJournal(tmp_path, HEADER, resume=True).episodes("gravmad")) == 1  # nothing was lost
    remove_journal(tmp_path)
    assert EvalJournal(tmp_path, HEADER, resume=False).episodes("gravmad") == {}


def test_a_damaged_line_before_the_last_is_an_error_not_a_silent_loss(tmp_path):
    journal = EvalJournal(tmp_path, HEADER, resume=False)
    journal.record("gravmad", ("push_button_light", 0, 10000), EPISODE)
    lines = (tmp_path / JOURNAL).read_text().splitlines()
    (tmp_path / JOURNAL).write_text("\n".join([lines[0], "garbage", lines[1]]) + "\n")
    with pytest.raises(JournalError, match="line 2 is not JSON"):
        EvalJournal(tmp_path, HEADER, resume=True)
