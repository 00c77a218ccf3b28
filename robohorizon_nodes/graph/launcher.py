"""Start, inspect and stop one supervised graph (behind launch_scripts/start_graph.sh and stop_graph.sh).

    python -m robohorizon_nodes.graph.launcher start --task T --preset cpu --actors 2 --run DIR --mae RUN
    python -m robohorizon_nodes.graph.launcher status --run DIR
    python -m robohorizon_nodes.graph.launcher stop --run DIR

start: prepares the expert demos (graph/demo_inputs.py: --demos DIR labelled in place if unlabelled, else
``train.num_demos`` generated into DIR/demos; the replay_node fills its demo pool from them), writes DIR/config.yaml
(every config section as run), DIR/versions.json (packages, git sha), DIR/supervisord.conf, then starts supervisord (daemonised; its pid in DIR/supervisord.pid, control socket
DIR/supervisor.sock, logs in DIR/logs/<program>.log) and waits until every program is RUNNING.
status: supervisorctl status, then which RUNNING nodes already serve ("ready": their log's ready line came after
their start) and which are still "starting" (graph/readiness.py); start ends with it too.
stop: SIGTERM to supervisord (it SIGINTs every node, SIGKILL after stopwaitsecs), then — should supervisord itself
have died — SIGTERM, then SIGKILL to any process still carrying this run's marker variable
ROBOHORIZON_GRAPH_RUN=<DIR> in its environment: exactly the processes this graph started, nothing else.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
import xmlrpc.client
from pathlib import Path

from robohorizon_nodes.graph.graph_spec import ROLES, GraphSettings, graph_programs
from robohorizon_nodes.graph.readiness import NodeReadiness, format_readiness
from robohorizon_nodes.graph.supervisor_config import SupervisorPaths, render_supervisord_conf

ROOT = Path(__file__).resolve().parent.parent.parent
RUN_MARKER_VAR = "ROBOHORIZON_GRAPH_RUN"
DEFAULT_RUN = "runs/graph"
# Passed through to the nodes only with the multi-machine opt-in (README "Past one machine").
NETWORK_VARS = ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_STATIC_PEERS", "ROS_DISCOVERY_SERVER",
                "FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE", "ROS_SUPER_CLIENT",
                "FASTDDS_BUILTIN_TRANSPORTS")


def node_environment(run_dir: Path, environ: dict[str, str] | None = None) -> dict[str, str]:
    """The variables every node gets: the run's ROS_DOMAIN_ID, localhost-only discovery unless
    ROBOHORIZON_NETWORK_DISCOVERY=1 (then the network settings pass through), the run marker, this checkout."""
    environ = dict(os.environ if environ is None else environ)
    env = {"ROS_DOMAIN_ID": environ.get("ROS_DOMAIN_ID", "42"), "PYTHONUNBUFFERED": "1",
           RUN_MARKER_VAR: str(run_dir.absolute()), "PYTHONPATH": str(ROOT),
           "RMW_IMPLEMENTATION": environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")}
    if "ROBOHORIZON_VENV" in environ:
        env["ROBOHORIZON_VENV"] = environ["ROBOHORIZON_VENV"]
    if environ.get("ROBOHORIZON_NETWORK_DISCOVERY") == "1":
        env["ROBOHORIZON_NETWORK_DISCOVERY"] = "1"
        env.update({k: environ[k] for k in NETWORK_VARS if k in environ})
    else:
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return env


def rpc(run_dir: Path) -> xmlrpc.client.ServerProxy:
    """supervisord's XML-RPC interface over the run's unix socket (``.supervisor.getAllProcessInfo()``, ...)."""
    from supervisor.xmlrpc import SupervisorTransport  # noqa: PLC0415

    transport = SupervisorTransport(None, None, SupervisorPaths(run_dir).server_url)
    return xmlrpc.client.ServerProxy("http://127.0.0.1", transport=transport)


def supervisord_pid(run_dir: Path) -> int | None:
    """The run's supervisord pid if that process is alive and is a supervisord, else None."""
    pidfile = SupervisorPaths(run_dir).pidfile
    try:
        pid = int(pidfile.read_text().strip())
        cmdline = Path(f"/proc/{pid}/cmdline").read_bytes()
    except (OSError, ValueError):
        return None
    return pid if b"supervisord" in cmdline else None


def marked_processes(run_dir: Path) -> list[int]:
    """Pids of live processes (of this user) whose environment carries this run's marker."""
    marker = f"{RUN_MARKER_VAR}={run_dir.absolute()}".encode()
    pids = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit() or int(entry) == os.getpid():
            continue
        try:
            environ = Path(f"/proc/{entry}/environ").read_bytes()
        except OSError:
            continue
        if marker in environ.split(b"\0"):
            pids.append(int(entry))
    return pids


def program_states(run_dir: Path) -> dict[str, dict]:
    """Program name -> supervisord's process info (``statename``, ``pid``, ``start``, ...)."""
    return {info["name"]: info for info in rpc(run_dir).supervisor.getAllProcessInfo()}


def wait_running(run_dir: Path, timeout_s: float, names: set[str] | None = None) -> dict[str, dict]:
    """Wait until every program (or ``names``) is RUNNING; raise RuntimeError naming the ones that are not."""
    deadline = time.monotonic() + timeout_s
    states: dict[str, dict] = {}
    while time.monotonic() < deadline:
        try:
            states = program_states(run_dir)
        except (OSError, xmlrpc.client.Fault):
            time.sleep(0.2)
            continue
        wanted = {n: s for n, s in states.items() if names is None or n in names}
        if wanted and all(s["statename"] == "RUNNING" for s in wanted.values()):
            return states
        if any(s["statename"] == "FATAL" for s in wanted.values()):
            break
        time.sleep(0.2)
    bad = {n: s["statename"] for n, s in states.items() if s["statename"] != "RUNNING"} or "no answer"
    raise RuntimeError(f"graph in {run_dir} did not come up within {timeout_s:.0f} s: {bad} "
                       f"(logs: {SupervisorPaths(run_dir).log_dir})")


def _mae_resolution(mae: Path) -> int:
    from robohorizon_nodes.sense.front_encoder import FrontEncoder  # noqa: PLC0415  (torch only when needed)

    return FrontEncoder.from_spec(mae).resolution


def _mae_path(mae: str | None) -> Path | None:
    """``--mae``: a pretraining run (made absolute: the nodes run elsewhere) or ``random:<seed>`` (tests only)."""
    from robohorizon_nodes.sense.front_encoder import RANDOM_PREFIX  # noqa: PLC0415

    if not mae:
        return None
    if mae.startswith(RANDOM_PREFIX):
        return Path(mae)
    path = Path(mae).absolute()
    if not (path / "checkpoint.pt").is_file():
        raise ValueError(f"--mae {path}: no checkpoint.pt (a `robohorizon pretrain` run directory)")
    return path


def build_settings(args: argparse.Namespace, run_dir: Path):
    from robohorizon_nodes.config import load_section, parse_override  # noqa: PLC0415
    from robohorizon_nodes.graph.demo_inputs import prepare_demo_store  # noqa: PLC0415
    from robohorizon_nodes.graph.run_record import resolve_sections  # noqa: PLC0415
    from robohorizon_nodes.sim.tasks import TASKS  # noqa: PLC0415

    if args.task not in TASKS:
        raise ValueError(f"--task {args.task!r}: unknown; known: {', '.join(TASKS)}")
    mae = _mae_path(args.mae)
    demos = Path(args.demos).absolute() if args.demos else None
    if demos is not None and not (demos / "meta" / "info.json").is_file():
        raise ValueError(f"--demos {demos}: not an episode store (no meta/info.json)")
    if args.recording and not Path(args.recording).is_file():
        raise ValueError(f"--recording {Path(args.recording).absolute()}: no such file")
    from robohorizon_nodes.train.variants import load_variant  # noqa: PLC0415

    variant = load_variant(getattr(args, "agent_config", None), getattr(args, "agent_set", None) or ())
    choices = resolve_sections(args.preset, dict(parse_override(item) for item in args.set), variant.overrides)
    resolution = _mae_resolution(mae) if mae else None
    only = tuple(args.only.split(",")) if args.only else ROLES
    if "replay" in only:     # the demo pool: without it the learner never samples
        train_cfg = load_section("train", preset=choices["train"].preset, overrides=choices["train"].overrides)
        replay_res = load_section("replay", preset=choices["replay"].preset).resolution
        demos = prepare_demo_store(args.task, demos, run_dir, resolution or replay_res, train_cfg.num_demos,
                                   printer=lambda line: print(f"start_graph: {line}", flush=True))
    extra: dict[str, tuple[str, ...]] = {}
    for item in args.param:
        role, sep, assignment = item.partition(":")
        if not sep or role not in ROLES or ":=" not in assignment:
            raise ValueError(f"--param {item!r}: expected ROLE:NAME:=VALUE with ROLE one of {', '.join(ROLES)}")
        extra[role] = extra.get(role, ()) + (assignment,)
    settings = GraphSettings(
        task=args.task, actors=args.actors, run_dir=run_dir, mae=mae, demos=demos,
        presets={name: c.preset for name, c in choices.items()},
        section_overrides={name: c.overrides for name, c in choices.items() if c.overrides},
        resolution=resolution, only=only, pair_offset=args.pair_offset,
        image_every_n=args.image_every_n, seed=args.seed, extra_params=extra, driver=args.driver,
        robot_ip=args.robot_ip, recording=Path(args.recording).absolute() if args.recording else None,
        camera_topics=tuple(t for t in args.camera_topics.split(",")) if args.camera_topics else None)
    return settings, choices


def start(args: argparse.Namespace) -> int:
    from robohorizon_nodes.graph.run_record import write_run_record  # noqa: PLC0415
    from robohorizon_nodes.data.atomic import atomic_write_text  # noqa: PLC0415

    run_dir = Path(args.run).absolute()
    if supervisord_pid(run_dir):
        print(f"start_graph: a graph is already running in {run_dir} (stop it: stop_graph.sh --run {run_dir})",
              file=sys.stderr)
        return 2
    try:
        settings, choices = build_settings(args, run_dir)
        env = node_environment(run_dir)
        programs = graph_programs(settings, ROOT)
        conf = render_supervisord_conf(programs, run_dir, env=env, workdir=ROOT,
                                       identifier=f"robohorizon:{run_dir.name}")
    except (ValueError, RuntimeError) as exc:   # bad arguments; demos the expert or the reward gate could not make
        print(f"start_graph: {exc}", file=sys.stderr)
        return 2
    paths = SupervisorPaths(run_dir)
    paths.log_dir.mkdir(parents=True, exist_ok=True)
    graph_info = {k: v for k, v in vars(settings).items() if k != "extra_params"} | {
        "extra_params": {k: list(v) for k, v in settings.extra_params.items()},
        "programs": [p.name for p in programs], "environment": env}
    write_run_record(run_dir, choices, graph_info, ROOT)
    atomic_write_text(paths.conf, conf)
    sup_env = dict(os.environ) | env
    supervisord = Path(sys.executable).with_name("supervisord")
    subprocess.run([str(supervisord), "-c", str(paths.conf)], env=sup_env, check=True, cwd=ROOT)
    print(f"start_graph: supervisord started for {run_dir} ({len(programs)} programs; ROS_DOMAIN_ID "
          f"{env['ROS_DOMAIN_ID']}, discovery {env.get('ROS_AUTOMATIC_DISCOVERY_RANGE', 'unset')})", flush=True)
    try:
        wait_running(run_dir, args.wait_s)
    except RuntimeError as exc:
        print(f"start_graph: {exc}", file=sys.stderr)
        status(run_dir)
        return 1
    return status(run_dir)


def status(run_dir: Path) -> int:
    paths = SupervisorPaths(run_dir)
    if not paths.conf.is_file():
        print(f"start_graph: no graph in {run_dir} (no supervisord.conf)", file=sys.stderr)
        return 2
    supervisorctl = Path(sys.executable).with_name("supervisorctl")
    done = subprocess.run([str(supervisorctl), "-c", str(paths.conf), "status"])
    try:   # RUNNING is supervisord's word for "up startsecs"; whether the node serves is in its log (readiness.py)
        print(f"nodes: {format_readiness(NodeReadiness(paths.log_dir).poll(program_states(run_dir)))}", flush=True)
    except (OSError, xmlrpc.client.Fault):
        pass   # supervisord unreachable: supervisorctl has said so
    # supervisorctl status exits 3 when some program is not RUNNING, 4 when it cannot reach supervisord
    return done.returncode


def _wait_gone(pids: list[int], timeout_s: float) -> list[int]:
    deadline = time.monotonic() + timeout_s
    alive = list(pids)
    while alive and time.monotonic() < deadline:
        time.sleep(0.1)
        alive = [p for p in alive if Path(f"/proc/{p}").exists() and not _is_zombie(p)]
    return alive


def _is_zombie(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z"
    except (OSError, IndexError):
        return True


def _signal(pids: list[int], sig: int) -> None:
    for pid in pids:
        try:
            os.kill(pid, sig)
        except ProcessLookupError:
            pass


def stop(run_dir: Path, timeout_s: float = 40.0) -> int:
    """Stop the graph in ``run_dir``; returns 0 when no process of it is left."""
    pid = supervisord_pid(run_dir)
    if pid:
        os.kill(pid, signal.SIGTERM)         # supervisord stops every program (SIGINT, SIGKILL after stopwaitsecs)
        if _wait_gone([pid], timeout_s):
            print(f"stop_graph: supervisord {pid} still alive after {timeout_s:.0f} s: SIGKILL", file=sys.stderr)
            _signal([pid], signal.SIGKILL)
    left = marked_processes(run_dir)
    if left:
        print(f"stop_graph: {len(left)} process(es) of {run_dir} outlived supervisord: SIGTERM {left}",
              file=sys.stderr)
        _signal(left, signal.SIGTERM)
        left = _wait_gone(left, 5.0)
        _signal(left, signal.SIGKILL)
        left = _wait_gone(left, 5.0)
    remaining = marked_processes(run_dir)
    print(f"stop_graph: {run_dir}: " + (f"still running {remaining}" if remaining else
                                        ("stopped" if pid else "nothing was running")), flush=True)
    return 1 if remaining else 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="start_graph.sh", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    s = sub.add_parser("start", help="write the run directory and start the supervised graph")
    s.add_argument("--task", required=True, help="task name (robohorizon tasks)")
    s.add_argument("--preset", default="cpu", help="train-section preset (cpu, paper, tiny); it names the "
                                                   "agent and replay presets; other sections take it if they have it")
    s.add_argument("--actors", type=int, default=1, help="number of sim+reward+actor pairs (default 1)")
    s.add_argument("--run", default=DEFAULT_RUN, metavar="DIR", help=f"run directory (default {DEFAULT_RUN})")
    s.add_argument("--mae", default=None, metavar="RUN",
                   help="a `robohorizon pretrain` run (checkpoint.pt), or random:<seed> (tests only)")
    s.add_argument("--demos", default=None, metavar="DIR",
                   help="episode store of expert demos (`robohorizon demos`); labelled in place first if it has no "
                        "reward labels; default: train.num_demos generated into DIR/demos")
    s.add_argument("--only", default=None, metavar="ROLES",
                   help=f"comma-separated subset of {','.join(ROLES)} (e.g. sim,reward,actor on a second host)")
    s.add_argument("--pair-offset", type=int, default=0, help="index of the first actor pair (second hosts)")
    s.add_argument("--image-every-n", type=int, default=10,
                   help="the recorder keeps the images of every n-th observation (0: none; default 10)")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a train-section value (as `robohorizon train --set`), e.g. train_ratio=4")
    s.add_argument("--agent-config", default=None, metavar="NAME|FILE",
                   help="agent variant (config/agents/<NAME>.yaml, as `robohorizon train --agent-config`): its "
                        "recognize / agent / replay / train overrides reach the nodes as ROS parameters")
    s.add_argument("--agent-set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override one field of the agent config (repeatable)")
    s.add_argument("--param", action="append", default=[], metavar="ROLE:NAME:=VALUE",
                   help="extra ROS parameter for every node of ROLE, e.g. learner:train_ratio:=4 (repeatable)")
    s.add_argument("--driver", choices=("sim", "franka", "playback"), default="sim",
                   help="the pairs' robot driver: sim (PyBullet sim_node), franka (a real arm, franka_driver_node; "
                        "README 'Running on a real Franka'), playback (replay --recording through the contract)")
    s.add_argument("--robot-ip", default=None, metavar="ADDR", help="--driver franka: the arm's FCI address")
    s.add_argument("--camera-topics", default=None, metavar="T1,T2,T3,T4",
                   help="--driver franka: four sensor_msgs/Image topics for front,left_shoulder,right_shoulder,wrist "
                        "(default: cameras/<view>/image_raw in the pair's namespace)")
    s.add_argument("--recording", default=None, metavar="FILE.mcap", help="--driver playback: the MCAP to replay")
    s.add_argument("--wait-s", type=float, default=120.0, help="how long to wait for every node to be RUNNING")
    for name in ("status", "stop"):
        p = sub.add_parser(name)
        p.add_argument("--run", default=DEFAULT_RUN, metavar="DIR", help=f"run directory (default {DEFAULT_RUN})")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.command == "start":
        return start(args)
    run_dir = Path(args.run).absolute()
    return status(run_dir) if args.command == "status" else stop(run_dir)


if __name__ == "__main__":
    sys.exit(main())
