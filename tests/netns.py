"""Two network namespaces joined by a veth pair, made and removed by the caller (root and a kernel that allows
network namespaces). Their addresses exist only inside the two namespaces: nothing of it touches the host's own
interfaces, so DDS traffic between them cannot reach another machine.

    with NetnsPair.create() as pair:           # NetnsUnavailable (with the kernel's words) where refused
        pair.command("a", ["bash", "x.sh"])     # ["ip", "netns", "exec", <ns a>, "bash", "x.sh"]
        pair.address("b")                       # "10.231.N.2"
        pair.wire_bytes("a")                    # bytes sent + received on a's end of the veth so far
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path


class NetnsUnavailable(RuntimeError):
    pass


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    done = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=30)
    if check and done.returncode != 0:
        raise NetnsUnavailable(f"ip {' '.join(args)}: {done.stderr.strip() or done.returncode}")
    return done


class NetnsPair:
    def __init__(self, tag: str, subnet_octet: int):
        self.names = {"a": f"rh{tag}a", "b": f"rh{tag}b"}
        self.links = {"a": f"rh{tag}va", "b": f"rh{tag}vb"}
        self.addresses = {"a": f"10.231.{subnet_octet}.1", "b": f"10.231.{subnet_octet}.2"}
        self.made: list[str] = []

    @classmethod
    def create(cls) -> "NetnsPair":
        pid = os.getpid()
        pair = cls(str(pid % 100_000), 1 + pid % 250)
        try:
            for side in ("a", "b"):
                _ip("netns", "add", pair.names[side])
                pair.made.append(pair.names[side])
            _ip("link", "add", pair.links["a"], "type", "veth", "peer", "name", pair.links["b"])
            for side in ("a", "b"):
                ns, link = pair.names[side], pair.links[side]
                _ip("link", "set", link, "netns", ns)
                _ip("-n", ns, "addr", "add", f"{pair.addresses[side]}/24", "dev", link)
                _ip("-n", ns, "link", "set", "lo", "up")
                _ip("-n", ns, "link", "set", link, "up")
        except (NetnsUnavailable, FileNotFoundError, subprocess.TimeoutExpired) as exc:
            pair.close()
            raise NetnsUnavailable(str(exc)) from exc
        return pair

    def command(self, side: str, argv: list[str]) -> list[str]:
        return ["ip", "netns", "exec", self.names[side], *argv]

    def address(self, side: str) -> str:
        return self.addresses[side]

    def wire_bytes(self, side: str) -> int:
        stats = Path("/sys/class/net") / self.links[side] / "statistics"
        read = subprocess.run(self.command(side, ["cat", str(stats / "tx_bytes"), str(stats / "rx_bytes")]),
                              capture_output=True, text=True, timeout=30, check=True)
        return sum(int(v) for v in read.stdout.split())

    def close(self) -> None:
        """Delete the namespaces (the veth goes with them); processes still inside keep theirs alive, so the
        caller ends its processes first."""
        for ns in reversed(self.made):
            _ip("netns", "del", ns, check=False)
        self.made = []

    def __enter__(self) -> "NetnsPair":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
