"""The ``ros2:`` section: ndod on ROS 2's wire protocol (DDS, through Cyclone DDS), opt-in. Light: no DDS
import here (ndod and ndoctl read every config, most without ROS 2)."""

from __future__ import annotations

import ipaddress
from dataclasses import dataclass
from typing import Annotated, Any
from xml.sax.saxutils import quoteattr

from ndoarm.config import FieldError, Key, load

LOOP_RATE_HZ = 1000.0


def _topic(why: str) -> Key:
    return Key(why, expect="a ROS 2 name: /, letters, digits, _")


@dataclass(frozen=True, slots=True)
class Ros2Config:
    """``ros2``: the topics and services ndod offers a ROS 2 system (docs/ros2.md)."""

    domain_id: Annotated[int, Key("the DDS domain (ROS_DOMAIN_ID)", "", 0, 232)] = 0
    interface: Annotated[
        str,
        Key("the network interface DDS binds to (lo: this host only; another needs allow_remote)"),
    ] = "lo"
    peers: Annotated[
        tuple[str, ...],
        Key(
            "the IP addresses DDS discovers participants at, by unicast (no multicast unless allow_remote)",
            expect="a list of IP addresses",
        ),
    ] = ("127.0.0.1",)
    allow_remote: Annotated[
        bool, Key("let DDS use an interface other than lo, peers off this host, and multicast")
    ] = False
    commands: Annotated[
        bool,
        Key(
            "take commands from DDS (joint_commands, joint_trajectory, the services). DDS has no access"
            " control: any process that reaches the domain may then drive the arm"
        ),
    ] = False
    command_velocities: Annotated[
        bool, Key("use joint_commands' velocities (else positions only: a velocity is extrapolated)")
    ] = False
    max_command_hz: Annotated[
        float,
        Key("commands a second at most (CHOSEN: twice the loop's rate); more are refused", "Hz", 1.0, 1e5),
    ] = 2000.0
    joint_states: Annotated[str, _topic("sensor_msgs/JointState out: the measured joints")] = "/joint_states"
    rate_hz: Annotated[
        float,
        Key(
            "JointState messages a second (CHOSEN: smooth for RViz and controllers), decimated from the loop",
            "Hz",
            1.0,
            LOOP_RATE_HZ,
            source="CHOSEN",
        ),
    ] = 250.0
    diagnostics: Annotated[str, _topic("diagnostic_msgs/DiagnosticArray out: state, fault, homing")] = (
        "/diagnostics"
    )
    diagnostics_hz: Annotated[
        float, Key("DiagnosticArray messages a second (CHOSEN: ROS's usual 1 Hz)", "Hz", 0.1, 50.0)
    ] = 1.0
    joint_commands: Annotated[
        str, _topic("sensor_msgs/JointState in: position (and velocity) setpoints, streamed")
    ] = "/joint_commands"
    joint_trajectory: Annotated[str, _topic("trajectory_msgs/JointTrajectory in: loaded and started")] = (
        "/ndod/joint_trajectory"
    )
    services: Annotated[
        str, _topic("the prefix of the std_srvs/Trigger services enable, disable, stop, estop, reset")
    ] = "/ndod"
    frame_id: Annotated[str, Key("the header's frame_id of what ndod publishes")] = ""
    reliability: Annotated[
        str,
        Key(
            "the QoS of ndod's topics: reliable (ROS 2's default profile) or best_effort (its sensor-data"
            " profile; a reliable subscriber does not match it)",
            choices=("reliable", "best_effort"),
        ),
    ] = "reliable"
    depth: Annotated[
        int, Key("the QoS history: the last this many samples kept per topic (ROS 2: 10)", "", 1, 1000)
    ] = 10

    def __post_init__(self) -> None:
        for key in ("joint_states", "diagnostics", "joint_commands", "joint_trajectory", "services"):
            name = getattr(self, key)
            parts = name.lstrip("/").split("/")
            if not name.startswith("/") or not all(p and (p[0].isalpha() or p[0] == "_") for p in parts):
                raise FieldError(key, f"expected an absolute ROS 2 name such as /joint_states, got {name!r}")
            if not all(p.replace("_", "a").isalnum() and p.isascii() for p in parts):
                raise FieldError(key, f"a ROS 2 name has letters, digits and _ only, got {name!r}")
        names = [
            getattr(self, k) for k in ("joint_states", "diagnostics", "joint_commands", "joint_trajectory")
        ]
        if len(set(names)) != len(names):
            raise FieldError("joint_commands", f"the topics must differ (one would read another): {names}")
        for p in self.peers:
            try:
                addr = ipaddress.ip_address(p)
            except ValueError:
                raise FieldError("peers", f"expected IP addresses (not names), got {p!r}") from None
            if "%" in p:
                raise FieldError("peers", f"an IPv6 scope id is not taken (the interface says it): {p!r}")
            if not addr.is_loopback and not self.allow_remote:
                raise FieldError("peers", f"{p} is not loopback: set allow_remote: true to reach it")
        if not self.interface or not all(c.isalnum() or c in "-_." for c in self.interface):
            raise FieldError("interface", f"expected a network interface's name, got {self.interface!r}")
        if self.interface != "lo" and not self.allow_remote:
            raise FieldError(
                "interface", f"{self.interface} is not lo: set allow_remote: true to speak DDS off this host"
            )


def parse_ros2(d: Any, path: str = "ros2") -> Ros2Config | None:
    """The section, or None when it is absent or null (off)."""
    return None if d is None else load(Ros2Config, d, path)


def cyclone_xml(cfg: Ros2Config) -> str:
    """Cyclone DDS's configuration for the section: the interface, unicast discovery of the peers, and
    multicast off unless allow_remote."""
    peers = "".join(f"<Peer address={quoteattr(p)}/>" for p in cfg.peers)
    multicast = "true" if cfg.allow_remote else "false"
    return (
        "<CycloneDDS><Domain><General>"
        f"<Interfaces><NetworkInterface name={quoteattr(cfg.interface)}/></Interfaces>"
        f"<AllowMulticast>{multicast}</AllowMulticast></General>"
        f"<Discovery><ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>50"
        f"</MaxAutoParticipantIndex><Peers>{peers}</Peers></Discovery></Domain></CycloneDDS>"
    )
