"""The sim CLI verbs: tasks, demos (episode store + MCAP, reproducible), contact-sheet."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from robohorizon_nodes.cli.main import main
from robohorizon_nodes.data.episode_store import EpisodeStore
from robohorizon_nodes.sim.scene import Scene


def test_tasks_lists_every_short_task_with_stages(capsys):
    assert main(["tasks"]) == 0
    out = capsys.readouterr().out
    for name in ("phone_on_base", "take_umbrella_out_of_stand", "put_rubbish_in_bin", "stack_wine"):
        assert f"{name}  (horizon 2" in out
    assert "stage 2: place_on_base" in out
    assert main(["tasks", "--task", "stack_wine", "--json"]) == 0
    spec = json.loads(capsys.readouterr().out)[0]
    assert spec["name"] == "stack_wine" and len(spec["stages"]) == 2


def test_tasks_rejects_an_unknown_task(capsys):
    assert main(["tasks", "--task", "nope"]) == 2
    assert "unknown task" in capsys.readouterr().err


def test_demos_are_byte_identical_for_the_same_seed_and_come_with_mcap(tmp_path):
    from robohorizon_nodes.data.mcap_io import read_observations

    args = ["demos", "--task", "phone_on_base", "--num", "2", "--seed", "3", "--no-progress"]
    assert main(args + ["--out", str(tmp_path / "a")]) == 0
    assert main(args + ["--out", str(tmp_path / "b")]) == 0
    for rel in ("episodes/episode_000000.npz", "episodes/episode_000001.npz", "meta/episodes.jsonl", "demos.mcap"):
        assert (tmp_path / "a" / rel).read_bytes() == (tmp_path / "b" / rel).read_bytes(), rel
    store = EpisodeStore(tmp_path / "a", create=False)
    assert len(store) == 2 and [r["seed"] for r in store.index] == [3, 4]
    episodes = list(store)
    assert all(ep.succeeded for ep in episodes)
    observations = list(read_observations(tmp_path / "a" / "demos.mcap"))
    assert len(observations) == sum(len(ep) for ep in episodes)
    first = observations[0]
    steps = [(ep, t) for ep in episodes for t in range(len(ep))]
    for obs, (ep, t) in zip(observations, steps):     # the MCAP holds every step of the store, in order
        assert np.array_equal(obs["images_array"], ep.images[t]) and obs["step_id"] == t
        assert obs["state"] == ep.state_dict(t) and np.array_equal(obs["joint_pos"], ep.joint_pos[t])
    assert first["joint_names"][0] == "panda_joint1" and first["task"] == "phone_on_base"
    with Scene() as scene:  # the recorded intrinsics are the scene's
        for view, k in scene.camera_k.items():
            assert np.allclose(first["camera_k"][view], k)


def test_demos_refuse_to_mix_into_an_existing_store(tmp_path, capsys):
    args = ["demos", "--task", "stack_wine", "--num", "1", "--out", str(tmp_path), "--no-progress", "--no-mcap"]
    assert main(args) == 0
    assert main(args) == 2
    assert "already holds episodes" in capsys.readouterr().err


def test_demos_at_96_pixels(tmp_path):
    assert main(["demos", "--task", "put_rubbish_in_bin", "--num", "1", "--out", str(tmp_path), "--resolution", "96",
                 "--no-progress", "--no-mcap"]) == 0
    assert EpisodeStore(tmp_path, create=False).load(0).images.shape[1:] == (4, 96, 96, 3)


@pytest.mark.parametrize("extra", [["--num", "0"], ["--num", "1", "--resolution", "8"],
                                   ["--num", "1", "--preset", "huge"], ["--num", "1", "--action-noise", "-0.01"],
                                   ["--num", "1", "--action-noise", "0.01", "--action-noise-prob", "1.5"]])
def test_demos_bad_input_is_a_one_line_error(tmp_path, capsys, extra):
    args = ["demos", "--task", "phone_on_base", "--out", str(tmp_path / "x"), "--no-progress"] + extra
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("robohorizon demos:") and len(err.splitlines()) == 1


def test_contact_sheet_shows_one_row_per_task(tmp_path):
    out = tmp_path / "sheet.png"
    assert main(["contact-sheet", "--task", "phone_on_base", "--task", "take_umbrella_out_of_stand",
                 "--out", str(out), "--no-progress"]) == 0
    image = cv2.imread(str(out))
    assert image is not None and image.shape[0] > 2 * 2 * 64 * 2  # two rows of 2x2 tiles at scale 2
    assert image.std() > 20


def test_stage_moments_are_the_first_frame_each_stage_completion_and_the_last():
    from robohorizon_nodes.cli.contact_sheet import stage_moments

    assert stage_moments(np.array([0, 0, 1, 1, 1, 2, 3, 3])) == [0, 2, 5, 6, 7]
    assert stage_moments(np.array([0, 0, 0])) == [0, 2]


def test_a_bad_preset_is_a_one_line_usage_error(tmp_path, capsys):
    from robohorizon_nodes.cli.main import main

    assert main(["demos", "--task", "phone_on_base", "--num", "1", "--out", str(tmp_path / "d"),
                 "--preset", "gpu"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("robohorizon demos: ") and "no preset 'gpu'" in err[-1]
