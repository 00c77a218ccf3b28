"""The supervisord configuration that runs one graph: one ``[program:x]`` per node process, all in a run directory.

``render_supervisord_conf(programs, run_dir)`` returns the INI text; ``SupervisorPaths(run_dir)`` names every file
it refers to. ROS-free and side-effect-free, so it is unit-tested without starting anything.

Choices (why, in a line each):
- control over a unix socket in the run directory (mode 0700), never an inet port: supervisorctl/XML-RPC can
  start arbitrary programs, so it must not be reachable from the network (or by other local users).
- ``autorestart=true`` with ``startsecs``: a node that dies after it has been up ``startsecs`` is restarted at once;
  one that dies sooner counts as a failed start and is retried with supervisord's growing delay (1 s, 2 s, 3 s ...)
  up to ``startretries`` times, then marked FATAL — that is the back-off (supervisord has no other knob).
- ``stopsignal=INT``: our nodes finalise their files (recordings, spools) on SIGINT; supervisord sends SIGKILL
  after ``stopwaitsecs``. ``stopasgroup``/``killasgroup``: a launch script's children are signalled with it.
- one log per node (stdout and stderr together), size-capped with backups so a long run's disk stays bounded.
"""

from __future__ import annotations

import dataclasses
import shlex
from pathlib import Path
from typing import Mapping, Sequence

# Linux's sockaddr_un.sun_path is 108 bytes including the terminating NUL.
MAX_UNIX_SOCKET_PATH = 107


@dataclasses.dataclass(frozen=True)
class ProgramSpec:
    """One supervised process: ``name`` (supervisor program name, also the log's name), ``argv`` (run as is,
    no shell), extra ``env``, start ``priority`` (lower starts first, stops last)."""

    name: str
    argv: tuple[str, ...]
    env: Mapping[str, str] = dataclasses.field(default_factory=dict)
    priority: int = 100

    def __post_init__(self):
        if not self.name or not all(c.isalnum() or c in "_-" for c in self.name):
            raise ValueError(f"ProgramSpec.name {self.name!r}: letters, digits, '_' and '-' only")
        if not self.argv:
            raise ValueError(f"ProgramSpec.argv of {self.name!r} is empty")


@dataclasses.dataclass(frozen=True)
class RestartPolicy:
    """supervisord's restart settings for every node (see the module docstring)."""

    startsecs: int = 15         # measured: replay_node's torch import + MAE load took > 5 s at load ~6; a crash
                                # inside startsecs is a failed start (back-off), after it an immediate restart
    startretries: int = 5       # back-off 1+2+3+4+5 s before a node that cannot start is FATAL
    stopwaitsecs: int = 15      # SIGINT -> SIGKILL; a node flushing a recording or checkpoint needs a few s
    log_maxbytes: str = "20MB"
    log_backups: int = 2


class SupervisorPaths:
    """Where the supervisor's files live inside a run directory."""

    def __init__(self, run_dir: str | Path):
        self.run_dir = Path(run_dir).absolute()
        self.conf = self.run_dir / "supervisord.conf"
        self.socket = self.run_dir / "supervisor.sock"
        self.pidfile = self.run_dir / "supervisord.pid"
        self.log_dir = self.run_dir / "logs"
        self.supervisord_log = self.log_dir / "supervisord.log"

    def node_log(self, name: str) -> Path:
        return self.log_dir / f"{name}.log"

    @property
    def server_url(self) -> str:
        return f"unix://{self.socket}"


def _quote_env(env: Mapping[str, str]) -> str:
    """supervisord's ``environment=KEY="value",...``: values double-quoted, '%' doubled (its expansion char)."""
    parts = []
    for key, value in env.items():
        if not key.isidentifier():
            raise ValueError(f"environment variable name {key!r} is not valid")
        text = str(value)
        if '"' in text or "\n" in text:
            raise ValueError(f"environment value of {key} contains a quote or newline: {text!r}")
        parts.append(f'{key}="{text.replace("%", "%%")}"')
    return ",".join(parts)


def _command(argv: Sequence[str]) -> str:
    # supervisord splits `command` with shlex and expands %(...)s: quote each word and escape '%'
    return " ".join(shlex.quote(str(a)) for a in argv).replace("%", "%%")


def render_supervisord_conf(programs: Sequence[ProgramSpec], run_dir: str | Path, *, env: Mapping[str, str],
                            workdir: str | Path, policy: RestartPolicy = RestartPolicy(),
                            identifier: str = "robohorizon") -> str:
    """The whole supervisord.conf for ``programs``. ``env`` goes to every program (each program's own ``env``
    on top); ``workdir`` is every program's working directory. Raises ValueError for duplicate names or a socket
    path longer than a unix socket may be."""
    paths = SupervisorPaths(run_dir)
    if len(str(paths.socket)) > MAX_UNIX_SOCKET_PATH:
        raise ValueError(f"run directory {paths.run_dir} is too long for a unix socket "
                         f"({len(str(paths.socket))} > {MAX_UNIX_SOCKET_PATH} characters); choose a shorter --run")
    names = [p.name for p in programs]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise ValueError(f"duplicate program names: {duplicates}")
    lines = [
        "; generated by robohorizon_nodes/graph/supervisor_config.py — regenerated on every start_graph.sh",
        "[unix_http_server]",
        f"file={paths.socket}",
        "chmod=0700",
        "",
        "[supervisord]",
        f"logfile={paths.supervisord_log}",
        "logfile_maxbytes=10MB",
        "logfile_backups=2",
        f"pidfile={paths.pidfile}",
        f"childlogdir={paths.log_dir}",
        f"directory={Path(workdir).absolute()}",
        f"identifier={identifier}",
        "nodaemon=false",
        "",
        "[rpcinterface:supervisor]",
        "supervisor.rpcinterface_factory = supervisor.rpcinterface:make_main_rpcinterface",
        "",
        "[supervisorctl]",
        f"serverurl={paths.server_url}",
        "",
    ]
    for prog in programs:
        lines += [
            f"[program:{prog.name}]",
            f"command={_command(prog.argv)}",
            f"directory={Path(workdir).absolute()}",
            f"environment={_quote_env({**env, **prog.env})}",
            f"priority={prog.priority}",
            "autostart=true",
            "autorestart=true",
            f"startsecs={policy.startsecs}",
            f"startretries={policy.startretries}",
            "stopsignal=INT",
            f"stopwaitsecs={policy.stopwaitsecs}",
            "stopasgroup=true",
            "killasgroup=true",
            "redirect_stderr=true",
            f"stdout_logfile={paths.node_log(prog.name)}",
            f"stdout_logfile_maxbytes={policy.log_maxbytes}",
            f"stdout_logfile_backups={policy.log_backups}",
            "",
        ]
    return "\n".join(lines)
