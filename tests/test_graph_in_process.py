"""The actor/learner graph in one process: sim + reward + actor + replay + learner nodes on
one executor, tiny agent preset, a few hundred env steps. The actor's policy version increases, the replay holds
the actor's episodes, the learner's update count advances past its demo-only pretraining."""

from __future__ import annotations

import json
import time

import pytest
import torch

from tests.graph_fixtures import make_learner, make_pair, make_replay


@pytest.fixture(autouse=True)
def one_thread():
    torch.set_num_threads(1)


def test_graph_steps_inserts_trains_and_swaps_weights(ros, tmp_path):
    replay = make_replay(ros, tmp_path, demos=1).replay
    learner = make_learner(ros, tmp_path)
    _, _, actor = make_pair(ros, 0, tmp_path)
    versions_seen = []
    t0 = time.monotonic()

    def progressed():
        if not versions_seen or versions_seen[-1] != actor.weights.version:
            versions_seen.append(actor.weights.version)
        return actor.counts["steps"] >= 300 and len(replay) - 1 >= 10

    ros.spin_until(progressed, timeout_s=600, what="300 env steps and 10 actor episodes in the replay")
    elapsed = time.monotonic() - t0
    online = [e for e in replay.episodes if e["pool"] == "online"]
    print(f"{actor.counts} in {elapsed:.0f} s; learner {learner.calls} updates, versions {versions_seen}; "
          f"replay {len(online)} online episodes, {replay.num_steps('online')} steps")
    assert actor.counts["rejected_observations"] == 0 and actor.counts["no_rewards"] == 0
    assert len(online) >= 10 and all(e["length"] == 21 for e in online)   # 20 actions + the first observation
    assert {json.loads(e["key"])[0] for e in online} == {"pair0"}
    assert learner.calls > learner.schedule.pretrain_updates + 10
    assert learner.calls <= learner.schedule.pretrain_updates + learner.env_steps // 4 + 1  # the ratio holds
    assert len([v for v in versions_seen if v > 0]) >= 3 and versions_seen == sorted(versions_seen)
    assert actor.sender.acked >= 3 * len(online) and len(actor.sender.spool) <= 3   # 21 steps = 3 chunks of 8


def test_two_actor_pairs_fill_one_replay_under_their_own_namespaces(ros, tmp_path):
    replay = make_replay(ros, tmp_path, demos=1).replay
    make_learner(ros, tmp_path)
    actors = [make_pair(ros, i, tmp_path, seed_base=1_000_000 * (i + 1))[2] for i in range(2)]
    ros.spin_until(lambda: all(a.counts["episodes"] >= 3 for a in actors) and len(replay) >= 7, timeout_s=300,
                   what="3 episodes from each pair in the replay")
    by_actor = {}
    for entry in replay.episodes:
        if entry["pool"] == "online":
            by_actor.setdefault(json.loads(entry["key"])[0], []).append(entry["seed"])
    assert set(by_actor) == {"pair0", "pair1"} and all(len(s) >= 3 for s in by_actor.values())
    assert min(by_actor["pair1"]) >= 2_000_000 > max(by_actor["pair0"])   # each pair stepped its own sim


def test_the_graph_trains_the_mae_online_and_the_actor_encodes_with_what_it_publishes(ros, tmp_path):
    """agent.mae_online in the graph: replay_node serves the stored views, learner_node steps the KMV-MAE with every
    update, and the actor acts on the front encoder that came with the weights it loaded, not the pretrained one."""
    import numpy as np

    from robohorizon_nodes.act.policy import Policy
    from robohorizon_nodes.data.episode import VIEW_NAMES
    from robohorizon_nodes.graph.policy_bundle import policy_bundle
    from robohorizon_nodes.sense.front_encoder import FrontEncoder
    from tests.graph_fixtures import ENCODER

    online = {"mae_online": True, "mae_batch_size": 2}
    replay = make_replay(ros, tmp_path, demos=1, serve_frames=True, stored_views=list(VIEW_NAMES)).replay
    # every batch asked in two parts, as a frame batch over the replay's message cap is (graph/split_sampler.py)
    learner = make_learner(ros, tmp_path, mae_run=ENCODER, sample_parts=2, **online)
    rows = []
    update = learner.cycle.update
    learner.cycle.update = lambda batch: (rows.append(batch["front"].shape[0]), update(batch))[1]
    _, _, actor = make_pair(ros, 0, tmp_path, **online)
    ros.spin_until(lambda: actor.weights.version >= 3 and actor.counts["steps"] >= 40
                   and learner.cycle.learner is not None and learner.cycle.learner.online_mae.updates >= 5,
                   timeout_s=600, what="3 policy versions at the actor, 40 env steps, 5 online MAE updates")
    for timer in learner.timers:        # hold the learner still: its newest version is the last
        timer.cancel()
    published = learner.latest
    ros.spin_until(lambda: actor.weights.version == published.version, timeout_s=120,
                   what=f"the actor on the learner's last version {published.version}")
    assert replay.serve_frames and any(e["pool"] == "online" for e in replay.episodes)
    assert rows and set(rows) == {learner.agent_cfg.batch_size}       # the two halves came back as one batch
    front = np.asarray(replay.sample(1, 1, clean=True)["front"][0], np.uint8)     # (1, H, W, 3)
    pretrained = FrontEncoder.from_spec(ENCODER)(front)
    check = Policy(actor.agent_cfg, actor.policy.feat_shape, 0.02, mae_cfg=FrontEncoder.from_spec(ENCODER).sense_cfg)
    check.load_weights(policy_bundle(published.version, bytes(published.blob), published.sha256))
    trained = check.front_encoder(front)        # the encoder of the version the actor holds
    assert actor.cycle.encoder is actor.policy.front_encoder
    np.testing.assert_allclose(actor.cycle.encoder(front), trained, rtol=1e-4, atol=1e-5)
    assert np.abs(trained - pretrained).max() > 1e-4, "the learner's MAE did not change"
