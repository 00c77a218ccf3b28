"""The replay core: alignment, key-horizon labels, pools, cached features, augmentation, durability, rejection."""

import dataclasses
import json

import numpy as np
import pytest
import torch

import robohorizon_nodes.data.replay_config  # noqa: F401  (registers the "replay" section)
from robohorizon_nodes.config import load_section
from robohorizon_nodes.data.augment import apply_shift_jitter, draw_shift_jitter, shifted_jittered_copies
from robohorizon_nodes.data.episode import EpisodeBuilder
from robohorizon_nodes.data.replay import Replay, horizon_labels
from robohorizon_nodes.data.replay_storage import MANIFEST, committed_seeds
from robohorizon_nodes.sense.keyframes import KeyHorizonSegmenter

torch.set_num_threads(1)

RES, MAX_DELTA_M = 16, 0.02


class CountingEncoder:
    """Deterministic fake encoder: (n, H, W, 3) uint8 -> (n, 4, 8); token 0 channel 0 = the image's mean pixel."""

    def __init__(self):
        self.images_seen = 0

    def __call__(self, images):
        self.images_seen += len(images)
        x = images.astype(np.float32)
        rows = x.reshape(len(x), 4, -1).mean(-1)  # four horizontal bands -> four tokens
        out = np.stack([rows + k for k in range(8)], axis=-1)
        out[:, 0, 0] = x.reshape(len(x), -1).mean(-1)
        return out


def cfg(**overrides):
    base = dict(resolution=RES, stored_views=["front"], augmented_copies=2, seq_len=20, batch_size=8,
                capacity_steps=10_000)
    return load_section("replay", preset="cpu", overrides={**base, **overrides})


def make_episode(length, tag, gripper=None, seed=0, noisy=False):
    """Front image = the constant ``tag * 40 + t`` (so a feature names its episode and step); action x at step t
    = (t + 1) / 50 in policy units; reward[t] = tag * 40 + t; joint velocities large (no stop keyframes)."""
    b = EpisodeBuilder("phone_on_base", seed, ("x",), meta={"tag": tag})
    rng = np.random.default_rng(seed)
    for t in range(length):
        value = tag * 40 + t
        images = np.full((4, RES, RES, 3), value, np.uint8)
        if noisy:
            images = rng.integers(0, 256, images.shape).astype(np.uint8)
        g = 1.0 if gripper is None else float(gripper[t])
        b.add(images=images, joint_pos=np.zeros(9), joint_vel=np.ones(9), gripper_open=g, gripper_opening_m=0.04,
              state=[0.0], action=[(t + 1) / 50 * MAX_DELTA_M, 0.0, 0.0, g], reward=float(value))
    return b.build()


def open_replay(root, encoder=None, **overrides):
    return Replay(root, cfg(**overrides), encoder or CountingEncoder(), KeyHorizonSegmenter(), MAX_DELTA_M, seed=3)


# ---- alignment -------------------------------------------------------------------------------------------------
def test_action_is_the_previous_steps_action_and_zero_where_is_first(tmp_path):
    replay = open_replay(tmp_path)
    for tag in range(4):  # 7-step episodes, 20-step sequences: every sequence crosses episode boundaries
        replay.insert(make_episode(7, tag, seed=tag), demo=tag == 0)
    batch = replay.sample(batch_size=16, clean=True)
    value = batch["feat"][:, :, 0, 0]  # = tag * 40 + t of the step's frame
    t = np.rint(value).astype(int) % 40
    assert np.allclose(value, np.rint(value))
    np.testing.assert_array_equal(batch["is_first"], t == 0)
    assert batch["is_first"][:, 1:].any()  # boundaries inside sequences were exercised
    expected_x = np.where(t == 0, 0.0, t / 50)  # to_policy(episode.action[t - 1]).x = t / 50
    np.testing.assert_allclose(batch["action"][..., 0], expected_x, atol=1e-6)
    np.testing.assert_array_equal(batch["action"][..., 1:3], 0.0)
    np.testing.assert_array_equal(batch["action"][..., 3][t > 0], 1.0)  # gripper open 1 -> +1
    np.testing.assert_array_equal(batch["action"][t == 0], 0.0)
    np.testing.assert_allclose(batch["reward"], value)  # reward of the state at t, not shifted



def test_an_action_within_the_round_off_slack_past_the_limit_is_served_at_exactly_one(tmp_path):
    over = MAX_DELTA_M * (1 + 5e-7)   # inside the sim range's float32 slack, so the replay stores it
    b = EpisodeBuilder("phone_on_base", 0, ("x",))
    for t in range(4):
        b.add(images=np.full((4, RES, RES, 3), t, np.uint8), joint_pos=np.zeros(9), joint_vel=np.ones(9),
              gripper_open=1.0, gripper_opening_m=0.04, state=[0.0], action=[over, -over, 0.0, 1.0], reward=0.0)
    replay = open_replay(tmp_path, seq_len=4)
    replay.insert(b.build(), demo=False)
    action = replay.sample(batch_size=8, clean=True)["action"]
    served = action[~np.all(action == 0.0, axis=-1)]
    assert len(served)
    np.testing.assert_array_equal(served[:, :2], np.tile([1.0, -1.0], (len(served), 1)))  # clipped into [-1, 1]

def test_horizon_labels_on_a_hand_made_keyframe_pattern():
    horizon_id, steps = horizon_labels([3, 7], 10)
    np.testing.assert_array_equal(horizon_id, [0, 0, 0, 1, 1, 1, 1, 2, 2, 2])
    np.testing.assert_array_equal(steps, [3, 2, 1, 4, 3, 2, 1, 3, 2, 1])
    horizon_id, steps = horizon_labels([9], 10)  # only the last frame
    np.testing.assert_array_equal(steps, np.arange(9, -1, -1)[:-1].tolist() + [1])


def test_sampled_horizon_fields_follow_the_episodes_keyframes(tmp_path):
    replay = open_replay(tmp_path, seq_len=12)
    gripper = [1] * 4 + [0] * 4 + [1] * 4  # changes at 4 and 8, last frame 11 -> keyframes [4, 8, 11]
    replay.insert(make_episode(12, 0, gripper=gripper), demo=True)
    assert replay.episodes[0]["keyframes"] == [4, 8, 11]
    batch = replay.sample(batch_size=6, clean=True)
    t = np.rint(batch["feat"][:, :, 0, 0]).astype(int)
    np.testing.assert_array_equal(batch["horizon_id"], np.searchsorted([4, 8, 11], t, side="right"))
    expected_steps = np.select([t < 4, t < 8, t < 11], [4 - t, 8 - t, 11 - t], 12 - t)
    np.testing.assert_array_equal(batch["steps_to_horizon_end"], expected_steps)


# ---- pools -----------------------------------------------------------------------------------------------------
def test_demo_and_online_sequences_come_at_the_configured_ratio(tmp_path):
    replay = open_replay(tmp_path, demo_fraction=0.25, seq_len=5)
    replay.insert(make_episode(30, 0, seed=0), demo=True)
    replay.insert(make_episode(30, 1, seed=1), demo=False)
    batch = replay.sample(batch_size=40, clean=True)
    tag = np.rint(batch["feat"][:, :, 0, 0]).astype(int) // 40
    assert batch["is_demo"][:10].all() and not batch["is_demo"][10:].any()
    assert (tag[:10] == 0).all()  # demo rows only from the demo episode
    online_tags = set(tag[10:].ravel().tolist())
    assert online_tags == {0, 1}  # the online pool holds the demos too (MV-MWM)
    only_demo = replay.sample(batch_size=8, demo_only=True)
    assert only_demo["is_demo"].all()


def test_every_step_of_short_demos_is_sampled_about_equally_often(tmp_path):
    """The BC baseline once never grasped: DreamerV2's prioritize_ends clamp (start = min(uniform, len - seq_len))
    on ~85-step demos with 50-step sequences sampled step 0 at 1% of the mean rate and steps 0..12 (the reach
    towards the phone) at <= 25%. With sequences continuing into the next episode a uniform start covers every
    step; the default config must keep it that way."""
    replay = open_replay(tmp_path)                       # the cpu preset's defaults, seq_len 20
    for tag in range(3):
        replay.insert(make_episode(33, tag, seed=tag), demo=True)   # episodes ~1.6 sequences long, as the demos
    counts = np.zeros(33)
    for _ in range(40):
        batch = replay.sample(batch_size=16, clean=True, demo_only=True)
        np.add.at(counts, np.rint(batch["feat"][:, :, 0, 0]).astype(int).ravel() % 40, 1)
    share = counts / counts.mean()
    assert share.min() > 0.6 and share.max() < 1.4, np.round(share, 2)


def test_sampling_without_episodes_raises(tmp_path):
    with pytest.raises(RuntimeError, match="cannot sample"):
        open_replay(tmp_path).sample()


# ---- features and augmentation ---------------------------------------------------------------------------------
def test_features_are_computed_once_per_frame_and_copy(tmp_path):
    enc = CountingEncoder()
    replay = open_replay(tmp_path, encoder=enc, augmented_copies=3, encode_batch=7)
    ep = make_episode(11, 0)
    replay.insert(ep, demo=False, key=("test", 0, 0))
    assert enc.images_seen == 4 * 11  # clean + 3 copies, each frame once
    replay.insert(ep, demo=False, key=("test", 0, 0))
    for _ in range(5):
        replay.sample(batch_size=4)
    assert enc.images_seen == 4 * 11
    enc2 = CountingEncoder()
    open_replay(tmp_path, encoder=enc2, augmented_copies=3, encode_batch=7).sample(batch_size=4)
    assert enc2.images_seen == 0


def test_features_the_actor_already_has_are_not_encoded_again(tmp_path):
    enc = CountingEncoder()
    replay = open_replay(tmp_path / "given", encoder=enc)
    ep = make_episode(9, 0, noisy=True)
    replay.insert(ep, demo=False, key="k", front_feat=CountingEncoder()(ep.images[:, 0]))
    assert enc.images_seen == 2 * 9  # the two augmented copies only
    encoded_here = open_replay(tmp_path / "encoded")
    encoded_here.insert(ep, demo=False, key="k")
    assert encoded_here.checksums() == replay.checksums()
    with pytest.raises(ValueError, match="front_feat"):
        replay.insert(ep, demo=False, key="k2", front_feat=np.zeros((8, 4, 8), np.float32))
    with pytest.raises(ValueError, match="front_feat"):
        replay.insert(ep, demo=False, key="k3", front_feat=np.zeros((9, 4, 7), np.float32))
    assert len(replay) == 1


def test_a_shift_moves_the_crop_window_and_identity_parameters_leave_the_frame_as_it_is():
    frames = np.random.default_rng(1).integers(0, 256, (3, RES, RES, 3)).astype(np.uint8)
    shift = np.array([[0, 0], [2, -3], [-4, 4]])
    out = apply_shift_jitter(frames, shift, np.ones(3), np.zeros(3))
    np.testing.assert_array_equal(out[0], frames[0])                       # the identity: copied as it is
    np.testing.assert_array_equal(out[1, :-2, 3:], frames[1, 2:, :-3])     # the window 2 down, 3 left
    np.testing.assert_array_equal(out[1, -2:], np.repeat(out[1, -3:-2], 2, axis=0))   # replicate padding
    np.testing.assert_array_equal(out[2, 4:, :-4], frames[2, :-4, 4:])
    brighter = apply_shift_jitter(frames[:1] // 2, np.zeros((1, 2), int), np.ones(1), np.full(1, 10.0))
    np.testing.assert_array_equal(brighter, frames[:1] // 2 + 10)


def test_copies_are_their_drawn_parameters_applied_one_copy_at_a_time():
    frames = np.random.default_rng(2).integers(0, 256, (5, RES, RES, 3)).astype(np.uint8)
    copies = shifted_jittered_copies(frames, 3, 4, 0.1, 0.1, np.random.default_rng(7))
    params = draw_shift_jitter(3, 5, 4, 0.1, 0.1, np.random.default_rng(7))
    assert np.abs(params.shift).max() <= 4 and np.abs(params.contrast - 1).max() <= 0.1
    for c in range(3):
        np.testing.assert_array_equal(copies[c], apply_shift_jitter(frames, params.shift[c], params.contrast[c],
                                                                    params.brightness[c]))


def test_augmented_copies_differ_from_the_clean_frame_and_are_reproducible(tmp_path):
    frames = np.random.default_rng(0).integers(0, 256, (6, RES, RES, 3)).astype(np.uint8)
    a = shifted_jittered_copies(frames, 3, 4, 0.1, 0.1, np.random.default_rng(5))
    b = shifted_jittered_copies(frames, 3, 4, 0.1, 0.1, np.random.default_rng(5))
    np.testing.assert_array_equal(a, b)
    assert all((a[c, i] != frames[i]).any() for c in range(3) for i in range(6))
    ep = make_episode(9, 0, noisy=True)
    r1, r2 = open_replay(tmp_path / "one"), open_replay(tmp_path / "two")
    r1.insert(ep, demo=True, key="k")
    r2.insert(ep, demo=True, key="k")
    assert r1.checksums() == r2.checksums()  # same key and seed -> byte-identical cached copies
    feat = r1.storage.load_feat(r1.episodes[0])
    assert feat.shape == (3, 9, 4, 8)
    assert all(not np.array_equal(feat[c], feat[0]) for c in (1, 2))
    np.testing.assert_allclose(feat[0], CountingEncoder()(ep.images[:, 0]).astype(np.float16))
    clean = r1.sample(batch_size=8, clean=True)["feat"]
    assert np.isin(clean[:, :, 0, 0], feat[0, :, 0, 0].astype(np.float32)).all()
    augmented = r1.sample(batch_size=32)["feat"][:, :, 0, 0]  # one copy per sequence, clean or augmented
    copy_of_row = [{c for c in range(3) if np.isin(row, feat[c, :, 0, 0].astype(np.float32)).all()}
                   for row in augmented]
    assert all(len(c) == 1 for c in copy_of_row) and set().union(*copy_of_row) == {0, 1, 2}


# ---- durability ------------------------------------------------------------------------------------------------
def test_reopen_keeps_every_episode_with_identical_checksums(tmp_path):
    replay = open_replay(tmp_path)
    for tag in range(5):
        replay.insert(make_episode(8 + tag, tag, seed=tag, noisy=True), demo=tag < 2, key=("sim", tag, 0))
    before = replay.checksums()
    reopened = open_replay(tmp_path)
    assert len(reopened) == 5 and reopened.num_steps() == replay.num_steps() == sum(8 + t for t in range(5))
    assert reopened.checksums() == before and reopened.verify() == []
    rng_a, rng_b = np.random.default_rng(1), np.random.default_rng(1)
    a, b = replay.sample(rng=rng_a), reopened.sample(rng=rng_b)
    for name in a:
        np.testing.assert_array_equal(a[name], b[name])


def test_a_corrupted_chunk_is_detected_on_reopen(tmp_path):
    replay = open_replay(tmp_path)
    replay.insert(make_episode(8, 0), demo=True)
    path = replay.storage.path(replay.episodes[0], "feat")
    data = bytearray(path.read_bytes())
    data[-1] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(RuntimeError, match="sha256"):
        open_replay(tmp_path)


def test_insert_is_idempotent_by_key(tmp_path):
    replay = open_replay(tmp_path)
    ep = make_episode(8, 0)
    key = replay.insert(ep, demo=False, key=("actor0", 3, 0))
    files = sorted(p.name for p in (tmp_path / "chunks").iterdir())
    assert replay.insert(ep, demo=False, key=("actor0", 3, 0)) == key
    assert ("actor0", 3, 0) in replay and key in replay and ("actor0", 3, 1) not in replay
    assert replay.insert(ep, demo=False) != key  # no key: keyed by content
    assert replay.insert(ep, demo=False) in replay and len(replay) == 2
    assert sorted(p.name for p in (tmp_path / "chunks").iterdir())[:3] == files
    with pytest.raises(ValueError, match="different content"):
        replay.insert(make_episode(8, 1), demo=False, key=("actor0", 3, 0))


def test_a_torn_insert_leaves_the_replay_consistent_on_reopen(tmp_path):
    replay = open_replay(tmp_path)
    replay.insert(make_episode(8, 0), demo=True, key="kept")
    manifest_before = (tmp_path / MANIFEST).read_bytes()
    # The insert's first step (chunk files written, fsynced) without its second (manifest replaced): a crash.
    feat = np.zeros((3, 5, 4, 8), np.float16)
    replay.storage.write_files({"key": "torn", "length": 5}, feat, np.zeros((5, 1, RES, RES, 3), np.uint8), {})
    (tmp_path / (MANIFEST + ".tmp")).write_bytes(b'{"half": ')  # a manifest write cut short
    assert len(list((tmp_path / "chunks").iterdir())) == 6
    reopened = open_replay(tmp_path)
    assert (tmp_path / MANIFEST).read_bytes() == manifest_before
    assert [e["key"] for e in reopened.episodes] == ["kept"] and reopened.verify() == []
    assert len(list((tmp_path / "chunks").iterdir())) == 3  # the unlisted files were removed
    reopened.insert(make_episode(6, 1), demo=False, key="next")
    assert open_replay(tmp_path).checksums() == reopened.checksums()


@pytest.mark.parametrize("field, corrupt, match", [
    ("action", lambda ep: ep.action.__setitem__((2, 0), np.nan), "Episode.action"),
    ("reward", lambda ep: ep.reward.__setitem__(1, np.inf), "Episode.reward"),
    ("joint_vel", lambda ep: ep.joint_vel.__setitem__((0, 0), np.nan), "Episode.joint_vel"),
    ("resolution", lambda ep: setattr(ep, "images", np.zeros((8, 4, 32, 32, 3), np.uint8)), "resolution"),
    ("views", lambda ep: setattr(ep, "view_names", ("wrist", "a", "b", "c")), "Episode.view_names"),
    ("action dims", lambda ep: setattr(ep, "action", np.zeros((8, 3), np.float32)), "Episode.action"),
    ("length", lambda ep: setattr(ep, "reward", np.zeros(7, np.float32)), "Episode.reward"),
])
def test_a_malformed_episode_is_rejected_with_nothing_stored(tmp_path, field, corrupt, match):
    replay = open_replay(tmp_path)
    ep = make_episode(8, 0)
    corrupt(ep)
    manifest_before = (tmp_path / MANIFEST).read_bytes()
    with pytest.raises(ValueError, match=match):
        replay.insert(ep, demo=False)
    assert len(replay) == 0 and list((tmp_path / "chunks").iterdir()) == []
    assert (tmp_path / MANIFEST).read_bytes() == manifest_before


def test_an_encoder_emitting_nan_is_rejected_with_nothing_stored(tmp_path):
    replay = open_replay(tmp_path, encoder=lambda x: np.full((len(x), 4, 8), np.nan, np.float32))
    with pytest.raises(ValueError, match="encoder output"):
        replay.insert(make_episode(8, 0), demo=False)
    assert len(replay) == 0 and list((tmp_path / "chunks").iterdir()) == []


def test_eviction_drops_the_oldest_online_episode_and_keeps_demos(tmp_path):
    replay = open_replay(tmp_path, capacity_steps=30)
    replay.insert(make_episode(10, 0), demo=True, key="demo")
    for name, tag in (("a", 1), ("b", 2), ("c", 3)):
        replay.insert(make_episode(10, tag), demo=False, key=name)
    assert [e["key"] for e in replay.episodes] == ["demo", "b", "c"]
    replay.insert(make_episode(25, 4), demo=True, key="demo2")  # over capacity: online goes, demos stay
    assert [e["key"] for e in replay.episodes] == ["demo", "demo2"]
    listed = {r["name"] for e in replay.episodes for r in e["files"].values()}
    assert {p.name for p in (tmp_path / "chunks").iterdir()} == listed
    tags = np.rint(replay.sample(batch_size=16, clean=True)["feat"][:, :, 0, 0]).astype(int) // 40
    assert set(tags.ravel().tolist()) <= {0, 4}
    assert open_replay(tmp_path, capacity_steps=30).checksums() == replay.checksums()


def test_online_steps_inserted_counts_every_committed_online_step_through_eviction_and_reopen(tmp_path):
    replay = open_replay(tmp_path, capacity_steps=30)
    replay.insert(make_episode(10, 0), demo=True, key="demo")          # demos are not env steps
    assert replay.online_steps_inserted == 0
    for name, tag in (("a", 1), ("b", 2), ("c", 3)):                   # "a" is evicted by "c"
        replay.insert(make_episode(10, tag), demo=False, key=name)
    replay.insert(make_episode(10, 1), demo=False, key="a")            # not there any more: stored again, counted
    replay.insert(make_episode(10, 3), demo=False, key="c")            # already stored: a no-op, not counted
    assert replay.num_steps("online") == 20 and replay.online_steps_inserted == 40
    reopened = open_replay(tmp_path, capacity_steps=30)
    assert reopened.online_steps_inserted == 40
    assert json.loads((tmp_path / MANIFEST).read_text())["online_steps_inserted"] == 40


def test_committed_seeds_keep_every_committed_episodes_seed_through_eviction_and_reopen(tmp_path):
    replay = open_replay(tmp_path, capacity_steps=30)
    replay.insert(make_episode(10, 0, seed=7), demo=True, key="demo-7")
    for seed in (1_000_003, 1_000_001, 1_000_002, 2_000_001, 1_000_005):     # two actors, 1_000_004 never came
        replay.insert(make_episode(10, 1, seed=seed), demo=False, key=f"online-{seed}")
    assert sorted(e["seed"] for e in replay.episodes if e["pool"] == "online") == [1_000_005, 2_000_001]
    expected = {"demo": [[7, 7]], "online": [[1_000_001, 1_000_003], [1_000_005, 1_000_005],
                                             [2_000_001, 2_000_001]]}
    assert committed_seeds(replay.storage.manifest) == expected
    open_replay(tmp_path, capacity_steps=30)
    assert json.loads((tmp_path / MANIFEST).read_text())["committed_seeds"] == expected


def test_reopening_with_another_layout_is_refused(tmp_path):
    open_replay(tmp_path).insert(make_episode(5, 0), demo=True)
    with pytest.raises(ValueError, match="augmented_copies"):
        open_replay(tmp_path, augmented_copies=4)


def test_presets_load_and_manifest_is_plain_json(tmp_path):
    cpu, paper = load_section("replay", preset="cpu"), load_section("replay", preset="paper")
    assert (cpu.batch_size, cpu.seq_len, cpu.stored_views) == (16, 50, ("front",))
    assert round(paper.batch_size * paper.demo_fraction) == 12 and paper.seq_len == 50  # MV-MWM 12 + 36 x 50
    assert dataclasses.asdict(paper)["stored_views"] == ("front", "left_shoulder", "right_shoulder", "wrist")
    open_replay(tmp_path).insert(make_episode(5, 0), demo=True)
    assert json.loads((tmp_path / MANIFEST).read_text())["entries"][0]["length"] == 5


# ---- real demos from the simulator -----------------------------------------------------------------------------
def test_real_sim_demos_through_a_random_kmv_mae(tmp_path):
    import robohorizon_nodes.sim.config  # noqa: F401
    from robohorizon_nodes.sense.kmv_mae import KMVMAE
    from robohorizon_nodes.sim.env import rollout_expert
    from robohorizon_nodes.sim.scene import Scene

    with Scene(load_section("sim", preset="cpu")) as scene:
        demos = [rollout_expert(scene, "phone_on_base", seed=s) for s in (0, 1)]
    sense_cfg = load_section("sense", preset="cpu")
    torch.manual_seed(0)
    model = KMVMAE(sense_cfg).eval()

    def encode(images):
        return model.encode_front(torch.from_numpy(images)).numpy()

    segmenter = KeyHorizonSegmenter.from_config(sense_cfg)
    rcfg = load_section("replay", preset="cpu", overrides={"batch_size": 4, "seq_len": 50})
    replay = Replay(tmp_path, rcfg, encode, segmenter, MAX_DELTA_M)
    for i, ep in enumerate(demos):
        replay.insert(ep, demo=True, key=("demos", ep.seed, i))
    for ep, entry in zip(demos, replay.episodes):
        assert entry["keyframes"] == segmenter.keyframes(ep.joint_vel, ep.gripper_open)
    batch = replay.sample(clean=True)
    assert batch["feat"].shape == (4, 50, 16, 128) and np.isfinite(batch["feat"]).all()
    assert (np.abs(batch["action"]) <= 1).all() and (batch["steps_to_horizon_end"] >= 1).all()
    feat = replay.storage.load_feat(replay.episodes[0])
    np.testing.assert_allclose(feat[0, :3], encode(demos[0].images[:3, 0]), atol=2e-2, rtol=2e-3)
    assert Replay(tmp_path, rcfg, None, segmenter, MAX_DELTA_M).checksums() == replay.checksums()
