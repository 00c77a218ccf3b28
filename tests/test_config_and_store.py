"""The typed YAML config loader and the on-disk episode store."""

import dataclasses
import json

import numpy as np
import pytest

from robohorizon_nodes import config
from robohorizon_nodes.config import ConfigError, load_section, parse_override, register_section
from robohorizon_nodes.data.episode import EpisodeBuilder
from robohorizon_nodes.data.episode_store import EpisodeStore, EpisodeStoreError


@dataclasses.dataclass
class _Pose:
    fov_deg: float = 60.0
    eye_m: tuple[float, float, float] = (0.0, 0.0, 1.0)


@dataclasses.dataclass
class _Section:
    width: int = 8
    rate_hz: float = 10.0
    name: str = "x"
    sizes: tuple[int, ...] = (1, 2)
    flag: bool = False
    camera: _Pose = dataclasses.field(default_factory=_Pose)

    def validate(self):
        if self.width <= 0:
            raise ValueError(f"width must be positive, got {self.width}")


@pytest.fixture
def config_dir(tmp_path, monkeypatch):
    monkeypatch.setitem(config.SECTIONS, "_test_section", f"{__name__}:_Section")
    (tmp_path / "_test_section.yaml").write_text(
        "presets:\n  cpu:\n    width: 4\n    camera: {fov_deg: 45}\n  paper:\n    rate_hz: 30\n")
    return tmp_path


def test_defaults_then_preset_then_overrides(config_dir):
    assert load_section("_test_section", config_dir=config_dir) == _Section()
    cfg = load_section("_test_section", preset="cpu", overrides={"flag": "true", "camera.eye_m": [1, 2, 3]},
                       config_dir=config_dir)
    assert (cfg.width, cfg.sizes, cfg.flag, cfg.rate_hz) == (4, (1, 2), True, 10.0)
    assert cfg.camera == _Pose(fov_deg=45.0, eye_m=(1.0, 2.0, 3.0))  # nested fields merge key by key


@pytest.mark.parametrize("kwargs,needle", [
    (dict(overrides={"widht": 3}), "unknown key(s) ['widht']"),
    (dict(overrides={"width": "wide"}), "width: expected an integer, got 'wide'"),
    (dict(overrides={"width": -1}), "width must be positive"),
    (dict(overrides={"camera.fov": 1.0}), "unknown key(s) ['fov']"),
    (dict(preset="gpu"), "no preset 'gpu'; available: ['cpu', 'paper']"),
])
def test_bad_config_fails_naming_file_and_key(config_dir, kwargs, needle):
    with pytest.raises(ConfigError) as exc:
        load_section("_test_section", config_dir=config_dir, **kwargs)
    assert needle in str(exc.value) and "_test_section.yaml" in str(exc.value)


def test_a_defaults_block_in_yaml_is_refused_not_ignored(config_dir):
    (config_dir / "_test_section.yaml").write_text("defaults:\n  width: 16\npresets:\n  cpu: {}\n")
    with pytest.raises(ConfigError, match="defaults live in the dataclass"):
        load_section("_test_section", config_dir=config_dir)


def test_register_section_checks_the_registry_row(monkeypatch):
    monkeypatch.setitem(config.SECTIONS, "_test_section", f"{__name__}:_Section")
    assert register_section("_test_section")(_Section) is _Section
    with pytest.raises(TypeError, match="SECTIONS lists"):
        register_section("_test_section")(_Pose)
    with pytest.raises(TypeError, match="has no row"):
        register_section("_no_such_section")(_Section)
    with pytest.raises(TypeError, match="must be a dataclass"):
        register_section("_test_section")(int)


def test_command_line_override_parses_yaml_values():
    assert parse_override("resolution=96") == ("resolution", 96)
    assert parse_override("sizes=[1, 2]") == ("sizes", [1, 2])
    with pytest.raises(ConfigError, match="key=value"):
        parse_override("resolution")


def episode(steps=4, seed=0, res=8, task="phone_on_base"):
    """Every field distinct from its default: random proprioception, rewards and stages, meta set."""
    rng = np.random.default_rng(seed)
    b = EpisodeBuilder(task, seed, ("phone.x", "grasped.phone"), description="put the phone on the base",
                       meta={"expert": "waypoints", "attempt": seed, "limits_m": [0.01, -0.0]})
    for t in range(steps):
        b.add(images=rng.integers(0, 256, (4, res, res, 3), dtype=np.uint8), joint_pos=rng.normal(size=9),
              joint_vel=rng.normal(size=9), gripper_open=float(t < 2), gripper_opening_m=rng.uniform(0, 0.08),
              state=[t * 0.1, rng.normal()], action=rng.normal(size=4), reward=rng.normal(), stage=min(t, 2),
              success=t == steps - 1)
    return b.build()


def test_store_round_trip_and_documented_meta(tmp_path):
    store = EpisodeStore(tmp_path / "s")
    eps = [episode(seed=1), episode(steps=6, seed=2)]
    for ep in eps:
        store.append(ep)
    again = EpisodeStore(tmp_path / "s", create=False)
    assert len(again) == 2
    back = again.load(1)
    assert np.array_equal(back.images, eps[1].images) and back.description == "put the phone on the base"
    info = json.loads((tmp_path / "s/meta/info.json").read_text())
    assert info["num_episodes"] == 2 and info["num_steps"] == 10 and info["fields"]["images"]["dtype"] == "uint8"
    with np.load(tmp_path / "s/episodes/episode_000000.npz") as z:  # readable without our code
        assert z["images"].shape == (4, 4, 8, 8, 3)


def test_store_round_trip_keeps_every_episode_field(tmp_path):
    """append + load from a freshly opened store gives back every field: arrays bit for bit (rewards and stages
    included), task, seed, names, description, meta."""
    eps = [episode(seed=1), episode(steps=6, seed=2, task="stack_wine")]
    store = EpisodeStore(tmp_path / "s")
    for ep in eps:
        store.append(ep)
    again = EpisodeStore(tmp_path / "s", create=False)
    for i, ep in enumerate(eps):
        assert np.any(ep.reward != 0) and len(set(ep.stage.tolist())) > 1  # the fixture really sets them
        assert again.load(i).differences(ep) == []
    light = again.load(1, with_images=False)
    assert light.differences(eps[1]) == ["images"]


def test_episodes_of_gives_a_tasks_episodes_in_append_order(tmp_path):
    store = EpisodeStore(tmp_path / "s")
    for seed, task in enumerate(["phone_on_base", "stack_wine", "phone_on_base", "phone_on_base"]):
        store.append(episode(seed=seed, task=task))
    assert [ep.seed for ep in store.episodes_of("phone_on_base")] == [0, 2, 3]
    assert [ep.seed for ep in store.episodes_of("phone_on_base", limit=2)] == [0, 2]
    assert [ep.seed for ep in store.episodes_of("stack_wine", with_images=False)] == [1]
    assert store.episodes_of("put_item_in_drawer") == [] and store.tasks() == ["phone_on_base", "stack_wine"]


def test_reward_labels_written_into_the_store_survive_reopening(tmp_path):
    store = EpisodeStore(tmp_path / "s")
    eps = [episode(seed=1), episode(seed=2)]
    for ep in eps:
        store.append(ep)
    reward, stage = np.linspace(0, 1, 4).astype(np.float32), np.array([0, 0, 1, 2], np.int16)
    store.write_reward_labels(1, reward, stage, {"program_sha256": "ab12", "backend": "offline"})
    again = EpisodeStore(tmp_path / "s", create=False)
    back = again.load(1)
    assert back.reward.tobytes() == reward.tobytes() and back.stage.tobytes() == stage.tobytes()
    assert back.reward_labels == {"program_sha256": "ab12", "backend": "offline", "sim_stage": [0, 1, 2, 2]}
    assert back.differences(eps[1]) == ["reward", "stage", "meta"]
    assert again.load(0).differences(eps[0]) == [] and again.load(0).reward_labels is None
    store.write_reward_labels(1, reward, stage[::-1].copy(), {"program_sha256": "cd34"})  # relabel: sim kept
    assert EpisodeStore(tmp_path / "s", create=False).load(1).reward_labels["sim_stage"] == [0, 1, 2, 2]
    with pytest.raises(ValueError, match="Episode.reward: has 3 steps"):
        store.write_reward_labels(0, reward[:3], stage[:3], {})


def test_torn_index_line_from_a_crash_loses_only_that_episode(tmp_path):
    store = EpisodeStore(tmp_path / "s")
    store.append(episode())
    with open(tmp_path / "s/meta/episodes.jsonl", "a") as f:
        f.write('{"index": 1, "file": "episode_0000')
    assert len(EpisodeStore(tmp_path / "s", create=False)) == 1


def test_store_rejects_mixed_resolutions_and_missing_dirs(tmp_path):
    store = EpisodeStore(tmp_path / "s")
    store.append(episode(res=8))
    with pytest.raises(EpisodeStoreError, match="resolution 16 differs from store resolution 8"):
        store.append(episode(res=16))
    with pytest.raises(EpisodeStoreError, match="not an episode store"):
        EpisodeStore(tmp_path / "nothing", create=False)


def test_episode_validation_names_the_bad_field():
    ep = episode()
    ep.joint_vel = ep.joint_vel[:2]
    with pytest.raises(ValueError, match="Episode.joint_vel: has 2 steps, images has 4"):
        ep.validate()


def test_loading_without_images_keeps_everything_else(tmp_path):
    store = EpisodeStore(tmp_path / "s")
    store.append(episode(steps=5))
    light = store.load(0, with_images=False)
    full = store.load(0)
    assert light.images.shape == (5, 4, 0, 0, 3)
    assert np.array_equal(light.state, full.state) and np.array_equal(light.action, full.action)
