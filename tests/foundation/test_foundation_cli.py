"""`gravmad-sim plan`: the command end to end through the `gravmad-sim` dispatcher (the real
simulator), its pictures, and its exit statuses."""

from __future__ import annotations

import cv2
import pytest

from sim_bridge.cli import main


def test_plan_prints_context_subtasks_subgoals_and_writes_pictures(tmp_path, capsys):
    out = tmp_path / "viz"
    main(["plan", "open the middle drawer", "--task", "open_drawer", "--variation", "1", "--seed", "2",
          "--detector", "som", "--viz", str(out)])
    text = capsys.readouterr().out
    assert "scene context (som+offline" in text and "placement=middle" in text
    assert "1. grasp the middle drawer's handle" in text and "2. pull the middle drawer open" in text
    assert "gripper 1->0 (holding)" in text and "gripper 0->1" in text
    som, goals = cv2.imread(str(out / "som.png")), cv2.imread(str(out / "subgoals.png"))
    assert som.shape == (512, 512, 3) and goals.shape == (256, 256, 3)


def test_refused_plan_exits_1_with_the_reason(capsys):
    with pytest.raises(SystemExit) as e:
        main(["plan", "open the purple drawer", "--task", "open_drawer"])
    assert e.value.code == 1
    out = capsys.readouterr().out
    assert "refused: no 'the purple drawer' in the scene" in out


@pytest.mark.parametrize("argv, message", [
    (["--task", "no_such_task"], "unknown task 'no_such_task'"),
    (["--task", "open_drawer", "--variation", "7"], "variation 7 out of range"),
    (["--task", "open_drawer", "--image-size", "5"], "--image-size must be in 32..1024"),
])
def test_usage_errors_exit_2(capsys, argv, message):
    with pytest.raises(SystemExit) as e:
        main(["plan", "open the top drawer", *argv])
    assert e.value.code == 2
    assert message in capsys.readouterr().err


def test_llm_planner_from_the_command_line(llm_server, monkeypatch, capsys, tmp_path):
    monkeypatch.setenv("GRAVMAD_LLM_BASE_URL", llm_server.base_url)
    monkeypatch.setenv("GRAVMAD_LLM_MODEL", "recorded-model")
    monkeypatch.setenv("GRAVMAD_LLM_CACHE_DIR", str(tmp_path / "cache"))
    main(["plan", "open the bottom drawer", "--task", "open_drawer", "--planner", "llm", "--no-fallback"])
    llm_text = capsys.readouterr().out
    assert "plan (llm (recorded-model))" in llm_text and len(llm_server.requests) == 3
    main(["plan", "open the bottom drawer", "--task", "open_drawer"])
    offline_text = capsys.readouterr().out
    # the same sub-goals (positions, grippers) as the offline planner's
    goals = [line.split(":")[0] for line in llm_text.splitlines() if "gripper" in line]
    assert goals and goals == [line.split(":")[0] for line in offline_text.splitlines() if "gripper" in line]
