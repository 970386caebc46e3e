"""A fleet across several hosts: four test hosts made of network namespaces on one bridge.

    vehicles-a  10.R.0.1   vehicle_sim sysids 1, 2, 3   (MAVLink/UDP to the gcs host)
    vehicles-b  10.R.0.2   vehicle_sim sysids 4, 5
    gcs         10.R.0.3   gcs --headless --bus --bus-connect tcp/10.R.0.4:7447 (v5 formation)
    observer    10.R.0.4   gcs router (zenoh's router, users file, roles) + a read-only observer

Nothing is on loopback between hosts: MAVLink crosses the bridge as UDP, fleet state as zenoh
through the router. The router listens beyond loopback, so it authenticates: the gcs logs in as
a station, the observer as a read-only observer (it sees every vehicle airborne; its command is
refused by the router's access control). The namespaces, veth pairs and the bridge (in a fifth, "switch" namespace,
so the machine's own network is untouched) are made here and deleted afterwards; the test
skips with the reason where namespaces cannot be made (not root, no iproute2, no CAP_NET_ADMIN).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from gcs.config import load_config
from gcs.shell.spawn import vehicle_command
from tests.support.procs import Child, stop
from tests.support.short_flights import FAST_LANDING, V5, V5_IN_ITS_SLOTS, edited

pytestmark = [pytest.mark.e2e, pytest.mark.slow]
WATCH = Path(__file__).with_name("watch_airborne.py")
SPEEDUP = 4.0
HOSTS = ("va", "vb", "gc", "ob")  # vehicles-a, vehicles-b, gcs, observer: host i has 10.R.0.(i+1)


def _ip(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=20)


class HostNet:
    """Namespaces ``sk<tag><host>`` joined by veth pairs to a bridge in ``sk<tag>sw``."""

    def __init__(self) -> None:
        self.tag = f"{os.getpid() % 10000:04d}"
        self.subnet = 100 + os.getpid() % 100  # 10.<subnet>.0.0/24
        self.made: list[str] = []

    def ns(self, host: str) -> str:
        return f"sk{self.tag}{host}"

    def addr(self, host: str) -> str:
        return f"10.{self.subnet}.0.{HOSTS.index(host) + 1}"

    def make(self) -> None:
        sw = self.ns("sw")
        self._ok("netns", "add", sw)
        self.made.append(sw)
        self._ok("-n", sw, "link", "add", "br0", "type", "bridge")
        self._ok("-n", sw, "link", "set", "br0", "up")
        for host in HOSTS:
            ns = self.ns(host)
            self._ok("netns", "add", ns)
            self.made.append(ns)
            # Both ends are made in the host's namespace, then one moves to the switch.
            self._ok("-n", ns, "link", "add", "eth0", "type", "veth", "peer", "name", f"p{host}")
            self._ok("-n", ns, "link", "set", f"p{host}", "netns", sw)
            self._ok("-n", sw, "link", "set", f"p{host}", "master", "br0", "up")
            self._ok("-n", ns, "addr", "add", f"{self.addr(host)}/24", "dev", "eth0")
            self._ok("-n", ns, "link", "set", "eth0", "up")
            self._ok("-n", ns, "link", "set", "lo", "up")

    def _ok(self, *args: str) -> None:
        r = _ip(*args)
        if r.returncode != 0:
            raise OSError(f"ip {' '.join(args)}: {r.stderr.strip()}")

    def delete(self) -> None:
        for ns in reversed(self.made):  # deleting a namespace deletes its veth ends
            _ip("netns", "del", ns)
        self.made.clear()

    def popen(self, host: str, cmd: list[str], **kw: Any) -> Child:
        return Child(["ip", "netns", "exec", self.ns(host), *cmd], **kw)


@pytest.fixture
def net() -> Iterator[HostNet]:
    if shutil.which("ip") is None:
        pytest.skip("no `ip` command (iproute2) to make test hosts")
    if os.geteuid() != 0:
        pytest.skip("network namespaces need root")
    n = HostNet()
    try:
        n.make()
    except (OSError, subprocess.TimeoutExpired) as exc:
        n.delete()
        pytest.skip(f"cannot make test hosts from network namespaces here: {exc}")
    try:
        yield n
    finally:
        n.delete()


def test_v5_formation_across_four_hosts_with_an_observer_through_a_router(net: HostNet, tmp_path: Path) -> None:
    # The V of five taking off in its slots, landing at 1.5 m/s (its form-up from a line abreast and
    # its landing speed are not what this is about): 12 s of formation, settled after 5.
    config = edited(V5, tmp_path, (*V5_IN_ITS_SLOTS, *FAST_LANDING, ("settle_s = 15.0", "settle_s = 5.0")))
    cfg = load_config(config)
    gcs_addr, router = net.addr("gc"), f"tcp/{net.addr('ob')}:7447"
    (tmp_path / "users.txt").write_text("gcs:station-secret\nviewer:viewer-secret\n")
    (tmp_path / "gcs.txt").write_text("gcs:station-secret\n")
    (tmp_path / "viewer.txt").write_text("viewer:viewer-secret\n")
    for secret in ("users.txt", "gcs.txt", "viewer.txt"):
        (tmp_path / secret).chmod(0o600)
    procs: list[Child] = []
    try:
        r = net.popen("ob", [sys.executable, "-m", "gcs.cli", "router", "--listen", router,
                             "--bus-users", str(tmp_path / "users.txt"), "--bus-station", "gcs",
                             "--bus-observer", "viewer"],
                      merge=True)
        procs.append(r)
        r.wait_line("routing on", 20)
        gcs = net.popen("gc", [sys.executable, "-m", "gcs.cli", "--headless", "--config", str(config),
                               "--speedup", str(SPEEDUP), "--duration", "12", "--log-dir", str(tmp_path / "logs"),
                               "--listen", f"udpin:{gcs_addr}:14550", "--bus", "--bus-connect", router,
                               "--bus-credentials", str(tmp_path / "gcs.txt")], merge=True)
        procs.append(gcs)
        watch = net.popen("ob", [sys.executable, str(WATCH), router, "5", "120",
                                 "--bus-credentials", str(tmp_path / "viewer.txt")], merge=True)
        procs.append(watch)
        for v in cfg.fleet.vehicles:
            host = "va" if v.sysid <= 3 else "vb"
            cmd = vehicle_command(cfg, v.sysid, gcs_addr, 14550, 14560 + v.sysid, SPEEDUP, bind_host=net.addr(host))
            procs.append(net.popen(host, cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        assert gcs.finish(150) == 0, gcs.out
        watch.finish(30)
        out, seen = gcs.out, watch.out
    finally:
        stop(procs)
    metrics = json.loads((tmp_path / "logs" / "metrics.json").read_text())
    assert set(metrics) == {"2", "3", "4", "5"}
    assert all(m["rms_m"] is not None and m["rms_m"] <= 0.1 for m in metrics.values()), metrics
    # The observer, on another host, saw every vehicle armed and airborne through the router, and
    # could not command: the router's access control dropped its query (no station answered).
    obs = json.loads(seen.strip().splitlines()[-1])
    assert obs["ok"] and obs["airborne"] == [1, 2, 3, 4, 5], seen
    assert not obs["reply"]["ok"] and obs["reply"]["error"].startswith("refused:"), obs
    assert "vehicles" in out and f"{gcs_addr}:14550" in out and "phase hold" not in out, out
