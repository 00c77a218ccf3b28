"""Which processes make up one actor/learner graph, and the command line of each (ROS-free).

    settings = GraphSettings(task="phone_on_base", preset="cpu", actors=2, run_dir=Path("runs/g"), mae=..., demos=...)
    programs = graph_programs(settings, root=repo_root)     # -> [ProgramSpec], for supervisor_config

The graph (ARCHITECTURE.md "The graph"): one ``replay`` and one ``learner`` (global, ``/robohorizon``), one
``recorder``, and per actor pair i a ``sim_<i>``, ``reward_<i>`` and ``actor_<i>`` under ``/robohorizon/pair<i>``
(graph_names.pair_namespace). ``only`` picks a subset of the roles, e.g. ``("sim", "reward", "actor")`` on a second
machine that adds actor pairs (``pair_offset`` keeps their names and actor ids distinct) to a graph elsewhere.
With ``train.graph_eval`` the graph also runs the eval pair ``sim_eval``, ``reward_eval``, ``actor_eval`` under
``/robohorizon/eval`` (graph_names.EVAL_PAIR_NAMESPACE): an actor in ``mode:=eval`` that never inserts and writes
periodic evaluation records to ``RUN/eval/metrics.jsonl`` (graph/eval_rounds.py); it reads the learner's
``RUN/learner/policy_versions.jsonl``, so it starts only where the ``learner`` role does.
Every node is started through its launch script (``launch_scripts/<node>.sh``), which sources env.sh.

The ``sim`` role is the robot driver of a pair, chosen by ``driver`` (nothing else in the graph knows which):
``sim`` (sim_node, PyBullet), ``franka`` (franka_driver_node on ``robot_ip`` with ``camera_topics``; one arm, so
one pair; its reward_node gets the human success key) or ``playback`` (playback_node replaying ``recording``).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from robohorizon_nodes import graph_names
from robohorizon_nodes.graph.policy_versions import VERSIONS_FILE
from robohorizon_nodes.graph.supervisor_config import ProgramSpec

ROLES = ("replay", "learner", "recorder", "sim", "reward", "actor")
PAIR_ROLES = ("sim", "reward", "actor")

# Start order (supervisord priority, lower first): storage before its clients, drivers before actors.
_PRIORITY = {"replay": 10, "learner": 20, "recorder": 30, "sim": 40, "reward": 50, "actor": 60}
# --driver -> the launch script (launch_scripts/<script>.sh) and program-name prefix of the pair's driver
DRIVERS = {"sim": ("sim_node", "sim"), "franka": ("franka_driver_node", "franka"),
           "playback": ("playback_node", "playback")}


@dataclasses.dataclass(frozen=True)
class GraphSettings:
    """What ``start_graph.sh`` was asked for. ``presets`` maps config section -> preset actually used
    (run_record.resolve_sections) and ``section_overrides`` its field overrides (passed as ROS parameters to the
    nodes that declare that section); ``image_every_n``: the recorder keeps every n-th observation's images
    (0 = none); ``extra_params``: role -> extra ``-p name:=value`` strings (tests, debugging)."""

    task: str
    actors: int
    run_dir: Path
    presets: dict[str, str | None]
    mae: Path | str | None = None      # a pretraining run dir, or random:<seed> (tests)
    demos: Path | None = None
    resolution: int | None = None
    only: tuple[str, ...] = ROLES
    pair_offset: int = 0
    image_every_n: int = 10
    seed: int = 0
    extra_params: dict[str, tuple[str, ...]] = dataclasses.field(default_factory=dict)
    section_overrides: dict[str, dict[str, object]] = dataclasses.field(default_factory=dict)
    driver: str = "sim"                     # sim | franka | playback (DRIVERS)
    robot_ip: str | None = None             # franka: the arm's FCI address
    camera_topics: tuple[str, ...] | None = None   # franka: four sensor_msgs/Image topics (front, left, right, wrist)
    recording: Path | None = None           # playback: the MCAP to replay

    def __post_init__(self):
        if self.driver not in DRIVERS:
            raise ValueError(f"driver {self.driver!r}: choose from {', '.join(DRIVERS)}")
        if self.driver == "franka":
            if not self.robot_ip:
                raise ValueError("--driver franka needs --robot-ip (the arm's FCI address)")
            if "sim" in self.only and self.actors != 1:
                raise ValueError(f"--driver franka drives one arm: --actors must be 1, got {self.actors}")
        elif self.robot_ip or self.camera_topics:
            raise ValueError(f"--robot-ip / --camera-topics are for --driver franka, not {self.driver}")
        if self.camera_topics is not None and len(self.camera_topics) != 4:
            raise ValueError(f"--camera-topics needs four comma-separated topics (front,left_shoulder,"
                             f"right_shoulder,wrist), got {list(self.camera_topics)}")
        if (self.driver == "playback") != (self.recording is not None):
            raise ValueError("--driver playback needs --recording FILE.mcap" if self.driver == "playback"
                             else f"--recording is for --driver playback, not {self.driver}")
        if self.actors < 0:
            raise ValueError(f"actors must be >= 0, got {self.actors}")
        if self.pair_offset < 0:
            raise ValueError(f"pair_offset must be >= 0, got {self.pair_offset}")
        if self.image_every_n < 0:
            raise ValueError(f"image_every_n must be >= 0 (0 = no images), got {self.image_every_n}")
        unknown = sorted(set(self.only) - set(ROLES))
        if unknown or not self.only:
            raise ValueError(f"only: unknown role(s) {unknown or '(none given)'}; choose from {', '.join(ROLES)}")
        if "actor" in self.only and self.mae is None and not self.extra_params.get("actor"):
            raise ValueError("the learner and actors need the frozen KMV-MAE: give --mae RUN_DIR "
                             "(a `robohorizon pretrain` run; `robohorizon train` pretrains one first)")
        if self.mae is not None and self.resolution is None:
            raise ValueError("resolution must be given with mae (the MAE's image size; the sims render at it)")

    @property
    def pair_indices(self) -> range:
        return range(self.pair_offset, self.pair_offset + self.actors)


def _ros_args(*, namespace: str | None = None, params: dict[str, object] | None = None,
              extra: tuple[str, ...] = ()) -> list[str]:
    args = ["--ros-args"]
    if namespace:
        args += ["-r", f"__ns:={namespace}"]
    for name, value in (params or {}).items():
        args += ["-p", f"{name}:={_param_text(value)}"]
    for item in extra:
        args += ["-p", item]
    return args


def _param_text(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ",".join(_param_text(v) for v in value) + "]"
    text = str(value)
    return text if text else '""'     # rcl reads the value as YAML: '""' is the empty string, '' a parse error


def recorded_topics(settings: GraphSettings) -> list[str]:
    """Observations, actions and rewards of every pair (absolute names)."""
    topics = []
    for i in settings.pair_indices:
        ns = graph_names.pair_namespace(i)
        topics += [graph_names.absolute(t, ns) for t in
                   (graph_names.OBSERVATION_TOPIC, graph_names.ACTION_TOPIC, graph_names.REWARD_TOPIC)]
    return topics


def _section(settings: GraphSettings, section: str) -> dict[str, object]:
    """ROS parameters that make a node's ``section`` what the run resolved: its preset, then its overrides."""
    return {"preset": settings.presets.get(section) or "", **settings.section_overrides.get(section, {})}


def _train_section(settings: GraphSettings) -> dict[str, object]:
    """The ``train`` section as the learner and the eval actor declare it (prefix ``train.``)."""
    return {f"train.{k}": v for k, v in _section(settings, "train").items()}


def _frame_batch_parts(settings: GraphSettings, agent) -> int:
    """In how many requests the learner asks for one frames batch (data/replay_config.py ``sample_parts``), from
    the replay section as replay_node will resolve it (its resolution is the encoder's when a KMV-MAE is given)."""
    from robohorizon_nodes.config import load_section  # noqa: PLC0415
    from robohorizon_nodes.data.replay_config import sample_parts  # noqa: PLC0415

    overrides = dict(settings.section_overrides.get("replay", {}))
    if settings.mae:
        overrides["resolution"] = settings.resolution
    replay = load_section("replay", preset=settings.presets.get("replay"), overrides=overrides)
    return sample_parts(replay, agent.batch_size, agent.seq_len, None, serve_frames=True, serve_proprio=agent.proprio)


def graph_programs(settings: GraphSettings, root: Path) -> list[ProgramSpec]:
    """Every process of the graph as a ProgramSpec, in start order."""
    run = settings.run_dir.absolute()
    scripts = root / "launch_scripts"

    def program(role: str, name: str, params: dict[str, object], namespace: str | None = None) -> ProgramSpec:
        argv = ("bash", str(scripts / f"{role}_node.sh"),
                *_ros_args(namespace=namespace, params=params, extra=settings.extra_params.get(role, ())))
        return ProgramSpec(name=name, argv=argv, priority=_PRIORITY[role])

    from robohorizon_nodes.config import load_section  # noqa: PLC0415

    train = load_section("train", preset=settings.presets.get("train"), overrides=settings.section_overrides.get(
        "train", {}))
    agent = load_section("agent", preset=settings.presets.get("agent"),
                         overrides=settings.section_overrides.get("agent", {}))
    programs: list[ProgramSpec] = []
    if "replay" in settings.only:
        # the drivers' action limit: the replay refuses actions beyond it, and scales the rest by it
        sim = load_section("sim", preset=settings.presets.get("sim"), overrides=settings.section_overrides.get("sim", {}))
        replay_params = {**_section(settings, "replay"), "root": run / "replay", "seed": settings.seed,
                         "max_delta_m": sim.max_delta_m}
        if settings.mae:   # the cameras whose features it caches: the ones the actors read (train.policy_views)
            replay_params |= {"mae_run": settings.mae, "resolution": settings.resolution,
                              "policy_views": list(train.policy_views)}
        # what the learner's agent trains on besides cached features (train/agent_kinds.py: replay_serving)
        replay_params |= {"serve_frames": agent.mae_online, "serve_proprio": agent.proprio}
        if settings.demos:    # the demo pool (a labelled store), filled once by replay_node at start
            replay_params |= {"demo_store": settings.demos, "task": settings.task}
        programs.append(program("replay", "replay", replay_params))
    if "learner" in settings.only:
        learner_params = {**_section(settings, "agent"), **_train_section(settings), "run_dir": run / "learner"}
        if agent.mae_online and settings.mae:     # the pretrained KMV-MAE the learner keeps training
            learner_params["mae_run"] = settings.mae
        if agent.mae_online:   # frame batches, asked in as many parts as the replay's message cap needs
            learner_params["sample_parts"] = _frame_batch_parts(settings, agent)
        programs.append(program("learner", "learner", learner_params))
    if "recorder" in settings.only:
        programs.append(program("recorder", "recorder", {
            "output": run / "recording" / "graph.mcap", "topics": recorded_topics(settings),
            "image_every_n": settings.image_every_n}))
    # (program suffix, namespace, sim seed offset, policy seed offset, seed_base)
    pairs = [(str(i), graph_names.pair_namespace(i), 1000 * (i + 1), i, 1_000_000 * (i + 1))
             for i in settings.pair_indices]
    if train.graph_eval and {"learner", "actor"} <= set(settings.only) and settings.driver == "sim":
        pairs.append(("eval", graph_names.EVAL_PAIR_NAMESPACE, 999, 999, 0))
    for i, ns, sim_seed, policy_seed, seed_base in pairs:
        if "sim" in settings.only:
            programs.append(_driver_program(settings, i, ns, scripts, sim_seed))
        if "reward" in settings.only:
            programs.append(program("reward", f"reward_{i}", {
                # on a real arm no program can rate an observation (no task state): the success key instead
                **_section(settings, "recognize"), "task": settings.task,
                "generate_on_start": settings.driver != "franka", "success_key": settings.driver == "franka",
                "run_dir": run / "reward" / ns.rsplit("/", 1)[-1],
                **({"demo_store": settings.demos} if settings.demos else {})}, ns))
        if "actor" in settings.only:
            actor_params: dict[str, object] = {
                **_section(settings, "agent"), "sim.preset": settings.presets.get("sim") or "", "actor_id": f"actor{i}",
                "task": settings.task, "run_dir": run / "actors", "policy_seed": settings.seed + policy_seed,
                "wait_for_weights": True,     # a (re)started actor's first episode runs on the learner's weights
                "seed_base": seed_base,
                "max_episode_steps": train.max_episode_steps}   # the one-process loop's episode limit
            if i == "eval":     # its seeds are train.eval_seed_base + k (graph/eval_rounds.py), never seed_base
                actor_params |= {"mode": "eval", "eval_dir": run / "eval",
                                 "learner_versions": run / "learner" / VERSIONS_FILE, **_train_section(settings)}
            if settings.mae:
                actor_params |= {"mae_run": settings.mae, "sim.resolution": settings.resolution,
                                 "policy_views": list(train.policy_views)}
            programs.append(program("actor", f"actor_{i}", actor_params, ns))
    return programs


def _driver_program(settings: GraphSettings, i: str, namespace: str, scripts: Path, sim_seed: int) -> ProgramSpec:
    """Pair ``i``'s robot driver: the same contract topics whichever ``settings.driver`` names."""
    script, prefix = DRIVERS[settings.driver]
    params: dict[str, object] = {**_section(settings, "sim")}    # every driver takes the sim limits and resolution
    if settings.resolution:
        params["resolution"] = settings.resolution
    if settings.driver == "sim":
        params |= {"task": settings.task, "seed": settings.seed + sim_seed}
    elif settings.driver == "franka":
        params |= {"task": settings.task, "franka.robot_ip": settings.robot_ip}
        if settings.camera_topics:
            params["franka.camera_topics"] = list(settings.camera_topics)
    else:
        params["recording"] = Path(settings.recording).absolute()
    argv = ("bash", str(scripts / f"{script}.sh"),
            *_ros_args(namespace=namespace, params=params, extra=settings.extra_params.get("sim", ())))
    return ProgramSpec(name=f"{prefix}_{i}", argv=argv, priority=_PRIORITY["sim"])
