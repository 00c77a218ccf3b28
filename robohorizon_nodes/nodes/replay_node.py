"""replay_node: the disk-backed replay as services; the logic is in data/replay*.py and data/rate_limiter.py.

``~/insert`` (InsertChunk, /robohorizon/replay_node/insert): one EpisodeChunk, keyed (actor_id, episode_id,
chunk_index). The reply comes after the chunk is durable (fsync); ``ok`` true = stored or already stored,
``duplicate`` true = this key with this content was already staged or committed (nothing written), ``ok`` false =
refused with the reason in ``message`` (malformed: array sizes, NaN/inf, unknown task, resolution, view names,
action width, over ``max_message_bytes``; or the same key with other content; nothing stored). ``episodes`` /
``steps`` = complete episodes / their steps in the replay after the call. An episode is sampled once its
``last_chunk`` and every earlier index are in (data/replay_chunks.py). So ``ok`` true promises durability, not
training: a chunk reaches training only if every other chunk of its episode arrives too. If one never does (its
actor was killed while spooling the episode, its spool dropped one when full, a chunk was refused, or the actor
never came back), the acknowledged chunks are dropped as stale, counted in ``~/stats``, and never sampled.

``~/sample`` (SampleBatch): ``batch_size`` / ``sequence_length`` 0 = the config's, ``seed`` -1 = the node's generator;
``ok`` false with the reason when the samples-per-insert limiter refuses (the learner retries later; the call never
blocks) or the replay cannot serve the batch. ``demo_only`` batches (the learner's demo-only pretraining, MV-MWM's
before any online step) neither need nor move the limiter: the ratio is between online inserts and the samples
that train on them, and counting 200 pretraining updates would hand the actors thousands of steps of lead.
With ``rate_limit_inserts`` a refused insert's message starts with "rate limited": the actor keeps the chunk and
waits (ros/chunk_sender.py). ``features`` = (B, L, N, D) float16 little-endian bytes (ros/sample_batch.py); with
``serve_frames`` (agent.mae_online: the learner trains the KMV-MAE and encodes with it) ``frames`` + ``front`` as uint8
bytes instead, with ``serve_proprio`` (agent.proprio) ``proprio`` too. A replay directory keeps the mode it was made in.

``~/stats`` (std_srvs/Trigger): counters as JSON (also logged every ``stats_period_s``).

No request ends the node. Every check of an insert (the whole request's bytes, strings included, against
``max_message_bytes``; integer fields; ``meta_json`` depth; actions in the sim range; the joint count; demo-pool
inserts only from ``demo_insert_actor_ids``, by default nobody: the ``demo_store`` loader fills the pool) runs before
the rate limiter and before anything is staged, so a refusal stores nothing and a malformed chunk is never told to
wait. A sample request that can never be served (over ``max_sample_sequences`` sequences or ``max_message_bytes``)
is refused saying so, before the limiter. Any other exception in a callback is answered ``ok`` false with
"internal error: <type>: <reason>", logged with its traceback and counted (``errors`` in ``~/stats``), and the node
goes on serving. Reasons are cut to ``REASON_CHARS``.

Threads: ``~/insert`` runs in one callback group and ``~/sample`` / ``~/stats`` / the stats timer in another, on a
two-thread executor, so the learner's batch is served while a chunk is being encoded (with one thread
the learner waited for data 58-65% of its time behind the encoder). The Replay guards its own index (data/replay.py);
the limiter has a lock here. In-process tests may still spin the node on a SingleThreadedExecutor (then the groups
simply take turns).

On start, before any service exists: ``demo_store`` (an episode store from `robohorizon demos`, labelled by
`robohorizon reward --task T --demos DIR`) puts every ``task`` demo into the demo pool, key ``demo-<seed>``, skipping
those already there (train/demos.fill_demo_pool, as the one-process trainer does); a store whose episodes carry no
reward labels is refused (ConfigError: the node does not start). Without demos the learner cannot sample.

Parameters: the ``replay`` config section (``preset`` and every ReplayConfig field, ros/params.py), and ``root`` (the
replay directory, required), ``demo_store`` / ``task`` (above; "" = no demos), ``mae_run`` (a KMV-MAE pretraining run dir whose ``encode_front`` gives the features;
``random:<seed>`` = a random cpu-preset MAE, TEST ONLY), ``policy_views`` (the cameras whose features are cached
and served, each encoded alone and their tokens stacked, ``train.policy_views``; default ``[front]``, the paper's;
the actors must read the same ones; the replay directory records them), ``max_delta_m`` (the sim's action limit, for
policy-unit actions), ``seed``, ``stats_period_s``, ``torch_threads`` (the encoder's; default 1), ``serve_frames`` /
``serve_proprio`` (above; the launcher sets them from the agent section).
"""

from __future__ import annotations

import json
import sys
import threading
import traceback
from collections import Counter

import numpy as np
import torch
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from std_srvs.srv import Trigger

from robohorizon_msgs.srv import InsertChunk, SampleBatch
from robohorizon_nodes import graph_names
from robohorizon_nodes.config import ConfigError
from robohorizon_nodes.data.episode import check_online_encoder_views
from robohorizon_nodes.data.episode_store import EpisodeStoreError
from robohorizon_nodes.data.rate_limiter import SampleToInsertRatio
from robohorizon_nodes.data.replay import Replay
from robohorizon_nodes.data.replay_config import check_frames_replay
from robohorizon_nodes.data.replay_chunks import ChunkedInserts
from robohorizon_nodes.data.replay_storage import ReplayStorageError
from robohorizon_nodes.ros.convert import chunk_to_episode
from robohorizon_nodes.ros.sample_batch import batch_to_response
from robohorizon_nodes.ros.node_main import run_node
from robohorizon_nodes.ros.params import declare_node_parameters, declare_section
from robohorizon_nodes.sense.front_encoder import FrontEncoder
from robohorizon_nodes.sense.keyframes import KeyHorizonSegmenter
from robohorizon_nodes.sim.config import SimConfig
from robohorizon_nodes.sim.tasks import task_names
from robohorizon_nodes.train.demos import fill_demo_pool

REASON_CHARS = 1_000  # our choice: a refusal's reason in a reply or log line (a hostile field may be megabytes)


def short(text: str, limit: int = REASON_CHARS) -> str:
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} chars)"


class ReplayNode(Node):
    def __init__(self, **kwargs):
        super().__init__("replay_node", namespace=kwargs.pop("namespace", graph_names.DEFAULT_NAMESPACE), **kwargs)
        self.cfg = declare_section(self, "replay")
        p = declare_node_parameters(self, {"root": "", "demo_store": "", "task": "", "mae_run": "",
                                           "policy_views": ["front"], "max_delta_m": SimConfig.max_delta_m,
                                           "seed": 0, "stats_period_s": 30.0, "torch_threads": 1,
                                           "serve_frames": False, "serve_proprio": False})
        if not p["root"]:
            raise ConfigError("replay_node: parameter root (the replay directory) is required")
        torch.set_num_threads(int(p["torch_threads"]))  # FINDINGS.md: 1-thread torch next to sims/learner shares best
        try:
            self.encoder = FrontEncoder.from_spec(p["mae_run"], views=p["policy_views"])
            check_online_encoder_views(self.encoder.views, p["serve_frames"])
        except ValueError as exc:
            raise ConfigError(f"replay_node: {exc}") from exc
        if self.encoder.resolution != self.cfg.resolution:
            raise ConfigError(f"replay_node: mae_run {p['mae_run']} encodes {self.encoder.resolution} px, "
                              f"replay resolution is {self.cfg.resolution}")
        if p["serve_frames"]:
            check_frames_replay(self.cfg, self.encoder.model)   # ConfigError: the MAE needs views the replay drops
        self.replay = Replay(p["root"], self.cfg, self.encoder, KeyHorizonSegmenter.from_config(self.encoder.sense_cfg),
                             float(p["max_delta_m"]), seed=int(p["seed"]), serve_frames=bool(p["serve_frames"]),
                             serve_proprio=bool(p["serve_proprio"]))
        if p["demo_store"]:
            self.fill_demos(p["demo_store"], p["task"])
        self.chunks = ChunkedInserts(self.replay, known_tasks=task_names(), log=self.get_logger().warning)
        for ep_key, why in self.chunks.commit_errors.items():
            self.get_logger().error(f"staged episode {ep_key} could not be committed on open: {why}")
        self.limiter = SampleToInsertRatio.resumed(self.cfg.samples_per_insert, self.cfg.min_size_to_sample,
                                                   self.cfg.error_buffer, self.replay.num_steps(),
                                                   self.cfg.insert_error_buffer or None)
        self.staged_chunks = self.chunks.staged_chunks  # refreshed by the insert thread (stats run on the other)
        self.limiter_lock = threading.Lock()  # the insert and sample threads both move the limiter
        self.counts: Counter = Counter()
        inserts, samples = MutuallyExclusiveCallbackGroup(), MutuallyExclusiveCallbackGroup()
        self.create_service(InsertChunk, graph_names.REPLAY_INSERT_SERVICE, self.on_insert, callback_group=inserts)
        self.create_service(SampleBatch, graph_names.REPLAY_SAMPLE_SERVICE, self.on_sample, callback_group=samples)
        self.create_service(Trigger, graph_names.REPLAY_STATS_SERVICE, self.on_stats, callback_group=samples)
        if p["stats_period_s"] > 0:
            self.create_timer(float(p["stats_period_s"]), lambda: self.get_logger().info(json.dumps(self.stats())),
                              callback_group=samples)
        self.get_logger().info(f"replay_node ready: root={p['root']} mae_run={p['mae_run']} "
                               f"policy_views {list(self.encoder.views)} " + json.dumps(self.stats()))

    def fill_demos(self, demo_store: str, task: str) -> None:
        if task not in task_names():
            raise ConfigError(f"replay_node: parameter task {task!r} (the demos' task) must be one of {task_names()}")
        try:
            added = fill_demo_pool(self.replay, demo_store, task, printer=self.get_logger().info)
        except (ValueError, EpisodeStoreError) as exc:
            raise ConfigError(f"replay_node: parameter demo_store {demo_store}: {exc}") from exc
        self.get_logger().info(f"demo pool: {added} demos added from {demo_store}, "
                               f"{sum(e['pool'] == 'demo' for e in self.replay.episodes)} demos "
                               f"({self.replay.num_steps('demo')} steps) in the replay")

    def stats(self) -> dict:
        return {"episodes": len(self.replay), "steps": self.replay.num_steps(),
                "demo_steps": self.replay.num_steps("demo"), "online_steps_inserted": self.replay.online_steps_inserted,
                "staged_chunks": self.staged_chunks, "staged_chunks_dropped": self.chunks.dropped_chunks,
                "inserts": self.counts["inserts"], "duplicates": self.counts["duplicates"],
                "refusals": self.counts["refusals"], "rate_limited": self.counts["rate_limited"],
                "samples": self.counts["samples"],
                "sample_refusals": self.counts["sample_refusals"], "errors": self.counts["errors"],
                "limiter_diff": round(self.limiter.diff, 1)}

    def internal_error(self, res, what: str, exc: Exception):
        """An unexpected exception in a callback: answered, logged with its traceback, counted; the node serves on."""
        self.counts["errors"] += 1
        self.get_logger().error(f"{what} failed unexpectedly; answered ok=false: "
                                f"{short(''.join(traceback.format_exception(exc)), 20 * REASON_CHARS)}")
        res.ok, res.message = False, short(f"internal error: {type(exc).__name__}: {exc}")
        return res

    def on_insert(self, req: InsertChunk.Request, res: InsertChunk.Response) -> InsertChunk.Response:
        try:
            return self.insert(req.chunk, res)
        except Exception as exc:  # no request may end the node
            self.staged_chunks = self.chunks.staged_chunks
            return self.internal_error(res, "insert", exc)

    def insert(self, msg, res: InsertChunk.Response) -> InsertChunk.Response:
        try:
            chunk = chunk_to_episode(msg, max_bytes=self.cfg.max_message_bytes)
            self.chunks.check(chunk, actor_id=msg.actor_id, demo=msg.demo)  # refusals before "wait"
            with self.limiter_lock:
                limited = self.cfg.rate_limit_inserts and self.limiter.check_insert(len(chunk), self.replay.num_steps())
            if limited:
                return self.rate_limited(res, limited)
            result = self.chunks.insert(chunk, actor_id=msg.actor_id, episode_id=msg.episode_id,
                                        chunk_index=msg.chunk_index, last_chunk=msg.last_chunk, demo=msg.demo)
        except (ValueError, OSError, ReplayStorageError) as exc:  # malformed, conflicting or unwritable: refused
            self.counts["refusals"] += 1
            self.get_logger().warning(f"insert refused ({short(msg.actor_id, 80)}, {msg.episode_id}, "
                                      f"{msg.chunk_index}): {short(str(exc))}")
            res.ok, res.message = False, short(str(exc))
        else:
            self.counts["duplicates" if result.duplicate else "inserts"] += 1
            self.counts["rate_limited_streak"] = 0
            with self.limiter_lock:
                self.limiter.record_insert(result.committed_steps)
            res.ok, res.duplicate, res.message = True, result.duplicate, result.message
        self.staged_chunks = self.chunks.staged_chunks
        res.episodes, res.steps = len(self.replay), self.replay.num_steps()
        return res

    def rate_limited(self, res: InsertChunk.Response, reason: str) -> InsertChunk.Response:
        """Back-pressure, not an error: counted apart, logged once per streak (actors retry with a growing backoff)."""
        if not self.counts["rate_limited_streak"]:
            self.get_logger().info(f"rate limiting inserts until the learner samples: {reason}")
        self.counts["rate_limited"] += 1
        self.counts["rate_limited_streak"] += 1
        res.ok, res.message = False, reason
        res.episodes, res.steps = len(self.replay), self.replay.num_steps()
        return res

    def on_sample(self, req: SampleBatch.Request, res: SampleBatch.Response) -> SampleBatch.Response:
        try:
            return self.sample(req, res)
        except Exception as exc:  # no request may end the node
            return self.internal_error(SampleBatch.Response(), "sample", exc)

    def sample(self, req: SampleBatch.Request, res: SampleBatch.Response) -> SampleBatch.Response:
        b, t_len = int(req.batch_size or self.cfg.batch_size), int(req.sequence_length or self.cfg.seq_len)
        res.replay_steps = self.replay.num_steps()
        res.online_steps_inserted = self.replay.online_steps_inserted
        reason = self.replay.sample_size_refusal(b, t_len)  # "never" before the limiter's "wait"
        if reason is None:
            with self.limiter_lock:  # demo-only batches (pretraining on the fixed demo pool) are outside the ratio
                reason = None if req.demo_only else self.limiter.check_sample(b, res.replay_steps)
        if reason is None:
            try:
                rng = None if req.seed < 0 else np.random.default_rng(req.seed)
                batch = self.replay.sample(b, t_len, clean=req.clean, demo_only=req.demo_only, rng=rng,
                                           feat_dtype=np.float16)
            except (RuntimeError, ValueError) as exc:
                reason = str(exc)
        if reason is not None:
            self.counts["sample_refusals"] += 1
            res.ok, res.message = False, reason
            return res
        with self.limiter_lock:
            if not req.demo_only:
                self.limiter.record_sample(b)
        self.counts["samples"] += 1
        batch_to_response(batch, res, res.replay_steps, res.online_steps_inserted)
        res.message = f"{b} x {t_len} from {len(self.replay)} episodes"
        return res

    def on_stats(self, _req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        try:
            res.success, res.message = True, json.dumps(self.stats())
        except Exception as exc:  # no request may end the node
            self.counts["errors"] += 1
            self.get_logger().error(f"stats failed unexpectedly: {''.join(traceback.format_exception(exc))}")
            res.success, res.message = False, short(f"internal error: {type(exc).__name__}: {exc}")
        return res


def main(argv=None) -> int:
    return run_node(ReplayNode, argv, threads=2)


if __name__ == "__main__":
    sys.exit(main())
