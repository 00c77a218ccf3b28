"""The supervised graph's generated files, without starting anything: supervisord.conf (parsed by supervisor's own
option parser), the process list of a graph, the nodes' environment, the recorder's image decimation."""

import shlex
from pathlib import Path

import pytest
from supervisor.datatypes import RestartUnconditionally
from supervisor.options import ServerOptions

from robohorizon_nodes.data.mcap_recorder import fresh_path, keeps_images
from robohorizon_nodes.graph.graph_spec import GraphSettings, graph_programs, recorded_topics
from robohorizon_nodes.graph.launcher import node_environment
from robohorizon_nodes.graph.supervisor_config import ProgramSpec, SupervisorPaths, render_supervisord_conf

ROOT = Path(__file__).resolve().parent.parent
PRESETS = {"sim": "cpu", "agent": "tiny", "replay": "cpu", "recognize": None}


def settings(tmp_path, **kw):
    base = dict(task="phone_on_base", actors=2, run_dir=tmp_path / "run", presets=PRESETS,
                mae=tmp_path / "mae", resolution=64)
    return GraphSettings(**(base | kw))


def parse(conf_text: str, tmp_path: Path):
    path = tmp_path / "supervisord.conf"
    path.write_text(conf_text)
    for line in conf_text.splitlines():     # supervisord checks that the log directories exist
        if line.startswith("logfile="):
            Path(line.split("=", 1)[1]).parent.mkdir(parents=True, exist_ok=True)
    opts = ServerOptions()
    opts.realize(args=["-c", str(path)])
    return opts, {g.name: g.process_configs[0] for g in opts.process_group_configs}


def test_two_actor_graph_has_every_node_with_pairs_namespaced(tmp_path):
    programs = graph_programs(settings(tmp_path), ROOT)
    names = [p.name for p in programs]
    assert names == ["replay", "learner", "recorder", "sim_0", "reward_0", "actor_0", "sim_1", "reward_1", "actor_1"]
    by_name = {p.name: p for p in programs}
    for i in (0, 1):
        for role in ("sim", "reward", "actor"):
            argv = by_name[f"{role}_{i}"].argv
            assert argv[1] == str(ROOT / "launch_scripts" / f"{role}_node.sh")
            assert argv[argv.index("-r") + 1] == f"__ns:=/robohorizon/pair{i}"
    assert "-r" not in by_name["replay"].argv and "-r" not in by_name["learner"].argv
    assert "actor_id:=actor1" in by_name["actor_1"].argv and "actor_id:=actor0" in by_name["actor_0"].argv
    assert "resolution:=64" in by_name["sim_0"].argv and "sim.resolution:=64" in by_name["actor_0"].argv
    assert "preset:=tiny" in by_name["actor_0"].argv and "preset:=tiny" in by_name["learner"].argv
    assert 'preset:=""' in by_name["reward_0"].argv     # no recognize preset: the dataclass defaults
    # the two sims get different seeds, or both actors would collect the same episodes
    seeds = {next(a for a in by_name[f"sim_{i}"].argv if a.startswith("seed:=")) for i in (0, 1)}
    assert len(seeds) == 2
    assert recorded_topics(settings(tmp_path))[:3] == ["/robohorizon/pair0/observation", "/robohorizon/pair0/action",
                                                       "/robohorizon/pair0/reward"]


def test_only_and_pair_offset_add_actor_pairs_for_a_second_host(tmp_path):
    programs = graph_programs(settings(tmp_path, only=("sim", "reward", "actor"), pair_offset=4, actors=1), ROOT)
    assert [p.name for p in programs] == ["sim_4", "reward_4", "actor_4"]
    with pytest.raises(ValueError, match="only"):
        settings(tmp_path, only=("sim", "learnr"))
    with pytest.raises(ValueError, match="--mae"):
        settings(tmp_path, mae=None, resolution=None)
    assert graph_programs(settings(tmp_path, mae=None, resolution=None, only=("sim", "recorder")), ROOT)


def test_supervisord_conf_restarts_nodes_logs_each_and_listens_only_on_a_private_unix_socket(tmp_path):
    run = tmp_path / "run"
    programs = graph_programs(settings(tmp_path), ROOT)
    env = node_environment(run, {"ROS_DOMAIN_ID": "147"})
    text = render_supervisord_conf(programs, run, env=env, workdir=ROOT)
    assert "inet_http_server" not in text
    opts, configs = parse(text, tmp_path)
    paths = SupervisorPaths(run)
    assert opts.server_configs[0]["family"] != 2                    # not AF_INET
    assert opts.server_configs[0]["file"] == str(paths.socket)
    assert opts.server_configs[0]["chmod"] == 0o700
    assert opts.pidfile == str(paths.pidfile)
    assert sorted(configs) == sorted(p.name for p in programs)
    for name, cfg in configs.items():
        assert cfg.autorestart is RestartUnconditionally and cfg.startsecs >= 1 and cfg.startretries >= 1
        assert cfg.stdout_logfile == str(paths.node_log(name)) and cfg.redirect_stderr
        assert cfg.stopsignal == 2 and cfg.killasgroup and cfg.stopasgroup      # SIGINT first: nodes flush
        assert cfg.environment["ROS_DOMAIN_ID"] == "147"
        assert cfg.environment["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
        assert cfg.environment["ROBOHORIZON_GRAPH_RUN"] == str(run.absolute())
    assert configs["replay"].priority < configs["learner"].priority < configs["actor_0"].priority
    # the command survives supervisord's shlex split unchanged
    assert tuple(configs["sim_1"].command.split()) == next(p for p in programs if p.name == "sim_1").argv


def test_environment_and_percent_signs_survive_supervisord_expansion(tmp_path):
    prog = ProgramSpec("odd", ("echo", "100%", "a b"), env={"X": "50% off"})
    _, configs = parse(render_supervisord_conf([prog], tmp_path / "r", env={"Y": "1"}, workdir=ROOT), tmp_path)
    assert configs["odd"].environment == {"Y": "1", "X": "50% off"}
    assert shlex.split(configs["odd"].command) == ["echo", "100%", "a b"]


def test_bad_programs_and_run_dirs_are_refused(tmp_path):
    prog = ProgramSpec("a", ("true",))
    with pytest.raises(ValueError, match="duplicate"):
        render_supervisord_conf([prog, prog], tmp_path, env={}, workdir=ROOT)
    with pytest.raises(ValueError, match="too long for a unix socket"):
        render_supervisord_conf([prog], tmp_path / ("x" * 120), env={}, workdir=ROOT)
    with pytest.raises(ValueError, match="name"):
        ProgramSpec("a b", ("true",))
    with pytest.raises(ValueError, match="quote"):
        render_supervisord_conf([ProgramSpec("a", ("true",), env={"Q": 'say "hi"'})], tmp_path, env={}, workdir=ROOT)


def test_nodes_get_localhost_discovery_unless_the_network_opt_in_is_set(tmp_path):
    env = node_environment(tmp_path, {"ROS_DOMAIN_ID": "150", "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"})
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST" and "ROBOHORIZON_NETWORK_DISCOVERY" not in env
    env = node_environment(tmp_path, {"ROBOHORIZON_NETWORK_DISCOVERY": "1", "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET",
                                      "ROS_DISCOVERY_SERVER": "10.0.0.2:11811"})
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET" and env["ROS_DISCOVERY_SERVER"] == "10.0.0.2:11811"
    assert env["ROS_DOMAIN_ID"] == "42"


def test_image_decimation_keeps_every_nth_step_of_each_episode():
    assert [s for s in range(12) if keeps_images(s, 5)] == [0, 5, 10]
    assert all(keeps_images(s, 1) for s in range(5)) and not any(keeps_images(s, 0) for s in range(5))
    with pytest.raises(ValueError, match="image_every_n"):
        keeps_images(0, -1)


def test_a_restarted_recorder_never_overwrites_a_recording(tmp_path):
    first = tmp_path / "graph.mcap"
    assert fresh_path(first) == first
    first.write_bytes(b"old")
    second = fresh_path(first)
    assert second == tmp_path / "graph.1.mcap"
    second.write_bytes(b"x")
    assert fresh_path(first) == tmp_path / "graph.2.mcap" and first.read_bytes() == b"old"


def test_driver_flag_swaps_only_the_pair_driver(tmp_path):
    """--driver franka|playback changes the driver program and nothing else the graph runs."""
    sim = {p.name: p for p in graph_programs(settings(tmp_path, actors=1), ROOT)}
    franka = {p.name: p for p in graph_programs(settings(tmp_path, actors=1, driver="franka", robot_ip="172.16.0.2",
                                                         camera_topics=("a", "b", "c", "d")), ROOT)}
    assert set(sim) - set(franka) == {"sim_0"} and set(franka) - set(sim) == {"franka_0"}
    argv = franka["franka_0"].argv
    assert argv[1] == str(ROOT / "launch_scripts" / "franka_driver_node.sh")
    assert "franka.robot_ip:=172.16.0.2" in argv and "franka.camera_topics:=[a,b,c,d]" in argv
    assert "resolution:=64" in argv and argv[argv.index("-r") + 1] == "__ns:=/robohorizon/pair0"
    for name in ("replay", "learner", "recorder", "actor_0"):
        assert franka[name].argv == sim[name].argv
    assert "success_key:=true" in franka["reward_0"].argv and "success_key:=false" in sim["reward_0"].argv
    assert "generate_on_start:=false" in franka["reward_0"].argv and "generate_on_start:=true" in sim["reward_0"].argv
    rec = tmp_path / "demo.mcap"
    playback = {p.name: p for p in graph_programs(settings(tmp_path, actors=2, driver="playback", recording=rec), ROOT)}
    assert f"recording:={rec}" in playback["playback_1"].argv and "sim_0" not in playback


@pytest.mark.parametrize("kw,match", [
    (dict(driver="franka"), "needs --robot-ip"),
    (dict(driver="franka", robot_ip="172.16.0.2", actors=2), "one arm"),
    (dict(driver="franka", robot_ip="172.16.0.2", actors=1, camera_topics=("a", "b")), "four"),
    (dict(driver="playback"), "needs --recording"),
    (dict(robot_ip="172.16.0.2"), "for --driver franka"),
    (dict(driver="mujoco"), "choose from sim, franka, playback"),
])
def test_driver_settings_that_cannot_work_are_refused(tmp_path, kw, match):
    with pytest.raises(ValueError, match=match):
        settings(tmp_path, **kw)


def test_the_replay_gets_the_drivers_action_limit(tmp_path):
    """The replay refuses stored actions beyond max_delta_m; with its own default it would refuse every chunk of a
    graph whose drivers allow more."""
    programs = {p.name: p for p in graph_programs(settings(tmp_path, section_overrides={"sim": {"max_delta_m": 0.05}}),
                                                  ROOT)}
    assert "max_delta_m:=0.05" in programs["replay"].argv and "max_delta_m:=0.05" in programs["sim_0"].argv
    assert "max_delta_m:=0.02" in {p.name: p for p in graph_programs(settings(tmp_path), ROOT)}["replay"].argv
