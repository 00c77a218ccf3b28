"""`robohorizon pretrain`: trains, resumes, evaluates a finished run, and refuses bad input with one line."""

from __future__ import annotations

import json

import pytest

from robohorizon_nodes.cli.main import main
from robohorizon_nodes.data.episode_store import EpisodeStore

TINY = ["--set", "resolution=32", "--set", "stem_channels=[8,8,16,16]", "--set", "width=32",
        "--set", "decoder_width=32", "--set", "encoder_depth=1", "--set", "decoder_depth=1", "--set", "heads=2",
        "--set", "batch_size=2", "--set", "holdout_episodes=1", "--set", "reward_source=episode",
        "--set", "image_every=1000", "--threads", "1", "--no-progress"]


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    from robohorizon_nodes.recognize.label import record_gate_demos

    root = tmp_path_factory.mktemp("demos")
    store = EpisodeStore(root)
    for ep in record_gate_demos("phone_on_base", 2, resolution_px=32, seeds=(0, 1)):
        store.append(ep)
    return str(root)


def test_pretrain_trains_resumes_and_evaluates(demos, tmp_path, capsys):
    run = tmp_path / "run"
    base = ["pretrain", "--task", "phone_on_base", "--demos", demos, "--preset", "cpu", "--out", str(run)] + TINY
    assert main(base + ["--steps", "2"]) == 0
    first = json.loads((run / "eval.json").read_text())
    assert first["step"] == 2 and first["front_only"]["masks"] == "front_only"
    assert list(first["front_visible_tokens_mse"]) == ["1", "2", "4"]  # 32 px: 2x2 tokens per view
    assert (run / "images" / "step_000002.png").is_file()

    assert main(base + ["--steps", "2"]) == 2  # a checkpoint is there and --resume was not given
    assert "pass --resume" in capsys.readouterr().err
    assert main(base + ["--steps", "3", "--resume"]) == 0
    assert json.loads((run / "eval.json").read_text())["step"] == 3
    saved_config = (run / "config.json").read_text()

    capsys.readouterr()
    assert main(base + ["--eval-only", "--set", "control_batch_fraction=0.9"]) == 0
    printed = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert printed["step"] == 3 and printed["recon_mse"] > 0
    assert (run / "config.json").read_text() == saved_config  # evaluating does not rewrite the training record


def test_pretrain_rejects_bad_input_with_one_line(demos, tmp_path, capsys):
    out = ["--out", str(tmp_path / "run")]
    assert main(["pretrain", "--task", "phone_on_base", "--demos", str(tmp_path / "missing")] + out) == 2
    assert "not an episode store" in capsys.readouterr().err
    assert main(["pretrain", "--task", "phone_on_base", "--demos", demos, "--eval-only"] + out) == 2
    assert "--eval-only needs" in capsys.readouterr().err
    assert main(["pretrain", "--task", "phone_on_base", "--demos", demos, "--set", "masking=everything"] + out) == 2
    assert "masking" in capsys.readouterr().err
    assert main(["pretrain", "--task", "stack_wine", "--demos", demos] + TINY + out) == 2
    assert "no demos of task" in capsys.readouterr().err
