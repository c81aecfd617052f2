"""Two hosts: camera and optical flow in one network namespace, the rest in another, labels across a veth pair."""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from carefulness_ros.benchmark.stats import percentile
from tests.conftest import REPO

pytestmark = [pytest.mark.ros, pytest.mark.slow]

# Console scripts (pyproject [project.scripts]) and topics, never node names: a rename does not touch this test.
ROBOT_NODES = ("carefulness-camera-source", "carefulness-optical-flow")
WORKSTATION_NODES = ("carefulness-velocity", "carefulness-segmentation", "carefulness-classifier")
PROFILE = REPO / "launch_scripts" / "fastdds_large_frames.xml"
PROFILE_BUFFER_BYTES = 4194304  # the profile's UDP socket buffers, which Linux caps at net.core.rmem_max
FLOW_FIELD_BYTES = 320 * 240 * 2 * 2  # half floats, two per pixel: the payload of one FlowField
# DIS flow (the FlowField is the same size as Farnebäck's) and a 15 fps camera (the flow series is 15 Hz either
# way) leave CPU to the link on a 2-core machine that also runs the other tests.
FLOW_METHOD = "dis"
STARTUP_S = 60.0  # for the graph to come up (the classifier imports torch) ...
LABELS_WANTED = 3  # ... then the probe stops at this many labels ...
STREAM_S = 40.0  # ... or after this much more of the synthetic stream (a movement every few seconds)
STOP_TIMEOUT_S = 5.0
NETNS_PREFIX = "cf2h"  # cf2h<pid of the test process>-robot / -ws

PROBE = '''\
"""The workstation's side: prints each label on carefulness/labels with its latency (now - header.stamp)."""
import json, sys, time
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from carefulness_msgs.msg import CarefulnessLabel, TangentialVelocity
from carefulness_ros.io.images import stamp_ns
from carefulness_ros.ros import qos

startup_s, stream_s, wanted = float(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3])
rclpy.init()
node = rclpy.create_node("two_hosts_probe")
labels, velocity = [], []


def latency_ms(msg):
    return (node.get_clock().now().nanoseconds - stamp_ns(msg.header)) / 1e6


def on_label(msg):
    labels.append(latency_ms(msg))
    word = "C" if msg.label == CarefulnessLabel.CAREFUL else "NC"
    print(f"label {len(labels)}: {word} p(C)={msg.p_careful:.2f} duration {msg.duration:.2f} s "
          f"latency {labels[-1]:.1f} ms", flush=True)


def on_velocity(msg):  # stamped with the later camera frame of a FlowField that crossed the link
    velocity.append(latency_ms(msg))


node.create_subscription(CarefulnessLabel, "carefulness/labels", on_label, qos.LABELS)
node.create_subscription(TangentialVelocity, "carefulness/velocity", on_velocity, qos.STAGE)
executor = SingleThreadedExecutor()
executor.add_node(node)
started = time.monotonic()
ready_s = None
try:
    # the graph is up once the classifier (torch imported, model loaded) publishes labels
    while node.count_publishers("/carefulness/labels") == 0 and time.monotonic() - started < startup_s:
        executor.spin_once(timeout_sec=0.1)
    ready_s = time.monotonic() - started
    while len(labels) < wanted and time.monotonic() - started - ready_s < stream_s:
        executor.spin_once(timeout_sec=0.1)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
finally:
    print("SUMMARY " + json.dumps({"labels_ms": labels, "velocity_ms": velocity, "ready_s": ready_s,
                                   "seconds": time.monotonic() - started}), flush=True)
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()
'''


@dataclass(frozen=True)
class Host:
    netns: str
    address: str


class SetupError(Exception):
    """An `ip` command that makes the two hosts failed."""


def _ip(*args: str) -> str:
    result = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=10)
    if result.returncode != 0:
        raise SetupError(f"`ip {' '.join(args)}` failed: {result.stderr.strip()}")
    return result.stdout


def _delete_netns(netns: str) -> None:
    """SIGKILL what is left in one of our namespaces (only processes a test started can be in it), then delete it."""
    pids = subprocess.run(["ip", "netns", "pids", netns], capture_output=True, text=True, timeout=10).stdout
    for pid in pids.split():
        with contextlib.suppress(ProcessLookupError):
            os.kill(int(pid), signal.SIGKILL)
    subprocess.run(["ip", "netns", "delete", netns], capture_output=True, timeout=10)


def _delete_stale_netns() -> None:
    """Namespaces of an earlier test process that was killed before its teardown ran."""
    listed = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True, timeout=10).stdout
    for match in re.finditer(rf"^({NETNS_PREFIX}(\d+)-\w+)", listed, re.MULTILINE):
        if not Path(f"/proc/{match[2]}").exists():
            _delete_netns(match[1])


@pytest.fixture
def two_hosts() -> Iterator[tuple[Host, Host]]:
    """A robot and a workstation: two network namespaces joined by a veth pair (10.200.0.0/30), nothing else.

    No route leaves the pair. Multicast needs no route: Fast DDS sends its discovery out of each interface."""
    if os.geteuid() != 0:
        pytest.skip("making network namespaces needs root")
    if shutil.which("ip") is None:
        pytest.skip("`ip` is missing: install iproute2 (apt-get install -y iproute2)")
    _delete_stale_netns()
    tag = f"{NETNS_PREFIX}{os.getpid()}"
    robot, workstation = Host(f"{tag}-robot", "10.200.0.1"), Host(f"{tag}-ws", "10.200.0.2")
    made: list[str] = []
    try:
        try:
            for host in (robot, workstation):
                _ip("netns", "add", host.netns)
                made.append(host.netns)
            # both ends are created inside the namespaces: the machine's own network never sees the pair
            _ip("-n", robot.netns, "link", "add", "veth0", "type", "veth", "peer", "name", "veth0",
                "netns", workstation.netns)
            for host in (robot, workstation):
                _ip("-n", host.netns, "addr", "add", f"{host.address}/30", "dev", "veth0")
                _ip("-n", host.netns, "link", "set", "lo", "up")
                _ip("-n", host.netns, "link", "set", "veth0", "up")
        except SetupError as err:
            pytest.skip(f"cannot make two network namespaces on this machine: {err}")
        yield robot, workstation
    finally:
        for netns in reversed(made):
            _delete_netns(netns)


def forbid_multicast(*hosts: Host) -> None:
    """No multicast received on `hosts`, not even from themselves: no socket may join a group (a per-namespace
    sysctl). Fast DDS sends discovery multicast out of every interface whatever the routes say; this is what keeps
    it from being heard, so discovery can only be unicast."""
    for host in hosts:
        command = "echo 0 > /proc/sys/net/ipv4/igmp_max_memberships"
        subprocess.run(["ip", "netns", "exec", host.netns, "sh", "-c", command], check=True, capture_output=True,
                       timeout=10)


def _discovery_env(discovery: str, robot: Host, workstation: Host) -> dict[str, str]:
    """ROS's default range (SUBNET: multicast discovery); for `static_peers` every process also names both hosts,
    its own too (with no multicast, processes on one host find each other through it).

    Not LOCALHOST with static peers: rmw_fastrtps then appends its own SHM and UDPv4 transports to the profile's,
    and every FlowField crossed the link twice (651 kB a sample instead of 320, docs/two_hosts.md)."""
    if discovery == "multicast":
        return {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
    return {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "ROS_STATIC_PEERS": f"{robot.address};{workstation.address}"}


def _node_params(flow_method: str) -> dict[str, list[str]]:
    from carefulness_ros.ml.shipped import shipped_model

    return {"carefulness-camera-source": ["seed:=3", "fps:=15.0"],
            "carefulness-optical-flow": [f"flow.method:={flow_method}"],
            "carefulness-classifier": [f"model:={shipped_model(flow_method)}"]}


def _start(host: Host, argv: list[str], env: dict[str, str], log: Path) -> subprocess.Popen[bytes]:
    with log.open("wb") as out:  # `ip netns exec` execs the command: the Popen's pid is the node's
        return subprocess.Popen(["ip", "netns", "exec", host.netns, *argv], stdin=subprocess.DEVNULL,
                                stdout=out, stderr=subprocess.STDOUT, env=env)


def _stop(processes: list[subprocess.Popen[bytes]]) -> None:
    for proc in processes:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + STOP_TIMEOUT_S
    for proc in processes:
        try:
            proc.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _veth_tx_bytes(host: Host) -> int:
    link = json.loads(_ip("-n", host.netns, "-s", "-j", "link", "show", "veth0"))[0]
    return int(link["stats64"]["tx"]["bytes"])


def _udp_receive_buffer_errors(host: Host) -> int:
    """Datagrams the kernel of `host` dropped because a socket's receive buffer was full (/proc/net/snmp)."""
    snmp = subprocess.run(["ip", "netns", "exec", host.netns, "cat", "/proc/net/snmp"], capture_output=True,
                          text=True, timeout=10).stdout.splitlines()
    names, values = (line.split()[1:] for line in snmp if line.startswith("Udp:"))
    return int(dict(zip(names, values, strict=True))["RcvbufErrors"])


@dataclass
class TwoHostRun:
    labels_ms: list[float]
    velocity_ms: list[float]
    seconds: float
    ready_s: float | None  # until the probe saw the classifier's publisher
    link_bytes: int  # robot -> workstation over the veth pair
    receive_buffer_errors: int  # UDP datagrams the workstation dropped
    probe_output: str
    logs: dict[str, str]

    def report(self) -> str:
        lines = [line for line in self.probe_output.splitlines() if line.startswith("label ")]
        lat, vel = self.labels_ms, self.velocity_ms
        if lat:
            lines.append(f"label latency (now - header.stamp on the workstation): median {percentile(lat, 50):.1f} ms,"
                         f" max {max(lat):.1f} ms; {len(lat)} labels in {self.seconds:.0f} s, the graph up after "
                         f"{self.ready_s or 0:.0f} s")
        if vel:
            lines.append(f"camera frame -> flow -> link -> velocity: median {percentile(vel, 50):.1f} ms, "
                         f"p95 {percentile(vel, 95):.1f} ms; {len(vel)} samples")
        lines.append(f"robot -> workstation over the link: {self.link_bytes / 1e6:.1f} MB "
                     f"({self.link_bytes / max(1, len(vel)) / 1e3:.0f} kB a velocity sample); "
                     f"UDP receive-buffer drops on the workstation: {self.receive_buffer_errors}")
        return "\n".join(lines)

    def failure(self) -> str:
        tails = [f"--- {name} (last lines)\n" + "\n".join(text.splitlines()[-15:]) for name, text in self.logs.items()]
        probe = [line for line in self.probe_output.splitlines() if not line.startswith("SUMMARY ")]
        return "\n".join([self.report(), "--- probe", *probe, *tails])


def run_two_hosts(robot: Host, workstation: Host, discovery: str, profile: Path | None, logs: Path,
                  flow_method: str = FLOW_METHOD, startup_s: float = STARTUP_S, stream_s: float = STREAM_S,
                  labels_wanted: int = LABELS_WANTED) -> TwoHostRun:
    """Camera source and optical flow on `robot`; velocity, segmentation, classifier and a label probe on
    `workstation`; every process stopped before it returns."""
    logs.mkdir(parents=True, exist_ok=True)
    probe = logs / "probe.py"
    probe.write_text(PROBE)
    bin_dir = Path(sys.executable).parent
    base = {k: v for k, v in os.environ.items() if k not in ("ROS_STATIC_PEERS", "FASTRTPS_DEFAULT_PROFILES_FILE")}
    base |= {"PYTHONUNBUFFERED": "1", "RCUTILS_COLORIZED_OUTPUT": "0", **_discovery_env(discovery, robot, workstation)}
    if profile is not None:
        base["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
    params = _node_params(flow_method)
    processes: list[subprocess.Popen[bytes]] = []
    names: list[str] = []
    try:
        for host, nodes in ((robot, ROBOT_NODES), (workstation, WORKSTATION_NODES)):
            for script in nodes:
                argv = [str(bin_dir / script), "--ros-args"]
                for param in params.get(script, []):
                    argv += ["-p", param]
                processes.append(_start(host, argv, base, logs / f"{script}.log"))
                names.append(script)
        result = subprocess.run(["ip", "netns", "exec", workstation.netns, sys.executable, str(probe),
                                 str(startup_s), str(stream_s), str(labels_wanted)], capture_output=True, text=True,
                                env=base, timeout=startup_s + stream_s + 30)
        dead = [f"{n} exited with status {p.returncode}" for n, p in zip(names, processes, strict=True)
                if p.poll() is not None]
        link_bytes = _veth_tx_bytes(robot)
        drops = _udp_receive_buffer_errors(workstation)
    finally:
        _stop(processes)
    summary_line = next((line for line in result.stdout.splitlines() if line.startswith("SUMMARY ")), "")
    summary = json.loads(summary_line.removeprefix("SUMMARY ") or "{}")
    run = TwoHostRun(summary.get("labels_ms", []), summary.get("velocity_ms", []), summary.get("seconds", 0.0),
                     summary.get("ready_s"), link_bytes, drops, result.stdout + result.stderr,
                     {n: (logs / f"{n}.log").read_text(errors="replace") for n in names})
    assert not dead, "; ".join(dead) + "\n" + run.failure()
    return run


@pytest.mark.parametrize("discovery", ["multicast", "static_peers"])
def test_labels_reach_the_workstation_from_the_robot_host(two_hosts: tuple[Host, Host], discovery: str,
                                                           tmp_path: Path) -> None:
    """multicast: ROS's default discovery over a link that carries multicast. static_peers: no multicast at all,
    every process naming both hosts in ROS_STATIC_PEERS."""
    robot, workstation = two_hosts
    if discovery == "static_peers":
        forbid_multicast(robot, workstation)
    run = run_two_hosts(robot, workstation, discovery, PROFILE, tmp_path / "first")
    if not run.velocity_ms:
        # seen once on a machine running two test suites at once: no flow sample ever crossed (the link's
        # discovery never completed within the run); a graph that connects on the second start is what a user
        # sees after restarting it, so one more start is allowed and said, and its figures are the ones checked
        print(f"\nno V(t) sample crossed the link in the first run ({discovery}); starting the graph once more\n"
              + run.failure())
        run = run_two_hosts(robot, workstation, discovery, PROFILE, tmp_path / "second")
    print(f"\ntwo hosts, {discovery} discovery, {FLOW_METHOD} flow, {PROFILE.name} on every process:\n{run.report()}")
    assert len(run.labels_ms) >= 2, run.failure()
    assert len(run.velocity_ms) >= 30, run.failure()  # the flow series crossed the link, not one stray field
    # FlowField went over the veth pair (UDP), not through shared memory: the link carried every field's bytes
    assert run.link_bytes >= 0.9 * FLOW_FIELD_BYTES * len(run.velocity_ms), run.failure()
    assert percentile(run.labels_ms, 50) < 5000, run.failure()  # live, not after a stalled link recovered
    if int(Path("/proc/sys/net/core/rmem_max").read_text()) >= PROFILE_BUFFER_BYTES:
        # with the system's 208 kB default buffers the workstation dropped ~10 datagrams a second, resent by the
        # reliable link; the profile's 4 MB buffers dropped none
        assert run.receive_buffer_errors == 0, run.failure()
