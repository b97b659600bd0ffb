"""ndod on a ROS 2 system's DDS (issue 27, ros2/bridge.py). The test is a ROS 2 node of its own: its DDS
types are written here from the ROS message definitions (not imported from ndoarm), and it speaks on the
loopback with unicast discovery only (no multicast anywhere)."""

import math
from dataclasses import dataclass

import pytest
from cyclonedds.core import Policy, Qos
from cyclonedds.domain import Domain, DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import float64, int32, int64, sequence, uint8, uint32, uint64
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

from ndoarm.config import ConfigError
from ndoarm.ipc import Client
from ndoarm.ros2.config import parse_ros2

from .support import Ndod, until, wait_until

DOMAIN = 42  # CHOSEN: a domain no other test uses
LOOPBACK = (
    "<CycloneDDS><Domain><General><Interfaces><NetworkInterface name='lo'/></Interfaces>"
    "<AllowMulticast>false</AllowMulticast></General><Discovery><ParticipantIndex>auto</ParticipantIndex>"
    "<Peers><Peer address='127.0.0.1'/></Peers></Discovery></Domain></CycloneDDS>"
)

# --- ROS 2 message definitions, as DDS types (pkg/msg/Type -> pkg::msg::dds_::Type_) -------------------


@dataclass
class Stamp(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32
    nanosec: uint32


@dataclass
class Dur(IdlStruct, typename="builtin_interfaces::msg::dds_::Duration_"):
    sec: int32
    nanosec: uint32


@dataclass
class Hdr(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Stamp
    frame_id: str


@dataclass
class JS(IdlStruct, typename="sensor_msgs::msg::dds_::JointState_"):
    header: Hdr
    name: sequence[str]
    position: sequence[float64]
    velocity: sequence[float64]
    effort: sequence[float64]


@dataclass
class KV(IdlStruct, typename="diagnostic_msgs::msg::dds_::KeyValue_"):
    key: str
    value: str


@dataclass
class DS(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticStatus_"):
    level: uint8
    name: str
    message: str
    hardware_id: str
    values: sequence[KV]


@dataclass
class DA(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticArray_"):
    header: Hdr
    status: sequence[DS]


@dataclass
class JTP(IdlStruct, typename="trajectory_msgs::msg::dds_::JointTrajectoryPoint_"):
    positions: sequence[float64]
    velocities: sequence[float64]
    accelerations: sequence[float64]
    effort: sequence[float64]
    time_from_start: Dur


@dataclass
class JT(IdlStruct, typename="trajectory_msgs::msg::dds_::JointTrajectory_"):
    header: Hdr
    joint_names: sequence[str]
    points: sequence[JTP]


@dataclass
class TrigReq(IdlStruct, typename="std_srvs::srv::dds_::Trigger_Request_"):  # rmw_cyclonedds' header first
    guid: uint64
    seq: int64
    structure_needs_at_least_one_member: uint8


@dataclass
class TrigRep(IdlStruct, typename="std_srvs::srv::dds_::Trigger_Response_"):
    guid: uint64
    seq: int64
    success: bool
    message: str


class Node:
    """The test's DDS participant: ROS 2's default QoS, a deep reader history (nothing lost between takes)."""

    def __init__(self) -> None:
        self.domain = Domain(DOMAIN, LOOPBACK)
        self.dp = DomainParticipant(DOMAIN)
        reliable = Policy.Reliability.Reliable(duration(milliseconds=100))
        self.qos = Qos(reliable, Policy.History.KeepLast(10))
        self.deep = Qos(reliable, Policy.History.KeepLast(5000))
        self.states = self.reader("rt/joint_states", JS)
        self.diag = self.reader("rt/diagnostics", DA)
        self.commands = self.writer("rt/joint_commands", JS)
        self.trajectory = self.writer("rt/ndod/joint_trajectory", JT)
        self.seq = 0
        self.services = {
            v: (self.writer(f"rq/ndod/{v}Request", TrigReq), self.reader(f"rr/ndod/{v}Reply", TrigRep))
            for v in ("enable", "disable", "stop", "estop", "reset")
        }

    def reader(self, name: str, typ: type) -> DataReader:
        return DataReader(self.dp, Topic(self.dp, name, typ, qos=self.qos), qos=self.deep)

    def writer(self, name: str, typ: type) -> DataWriter:
        return DataWriter(self.dp, Topic(self.dp, name, typ, qos=self.qos), qos=self.qos)

    def matched(self, writer: DataWriter) -> bool:
        return bool(writer.get_matched_subscriptions())

    def next_state(self, timeout: float = 30.0) -> JS:
        got: list[JS] = []
        wait_until(lambda: bool(got.extend(self.states.take(N=5000)) or got), "a JointState", timeout)
        return got[-1]

    def call(self, verb: str) -> TrigRep:
        w, r = self.services[verb]
        wait_until(lambda: self.matched(w), f"the {verb} service")
        self.seq += 1
        w.write(TrigReq(0x1234, self.seq, 0))
        got: list[TrigRep] = []
        wait_until(lambda: any(x.seq == self.seq for x in (got.extend(r.take(N=10)) or got)), f"{verb} reply")
        return next(x for x in got if x.seq == self.seq)


@pytest.fixture(scope="module")
def ros(tmp_path_factory):
    d = Ndod(tmp_path_factory.mktemp("ros2"), yaml=f"ros2: {{domain_id: {DOMAIN}, commands: true}}\n")
    node = Node()
    try:
        yield d, node
    finally:
        d.stop()


def _stats(d: Ndod) -> dict:
    with Client(d.sock) as c:
        return c.call("stats")["ros2"]


def _refused(d: Ndod, reason: str) -> int:
    return _stats(d)["refused"].get(reason, 0)


def _command(node: Node, names, q, qd=()) -> None:
    node.commands.write(JS(Hdr(Stamp(0, 0), ""), list(names), list(q), list(qd), []))


NAMES = ["yaw", "shoulder", "elbow"]  # configs/sim.yaml's joints


def test_joint_states_carry_the_configs_names_and_the_measured_angles(ros):
    d, node = ros
    m = node.next_state()
    st = d.status()
    assert list(m.name) == [j["name"] for j in st["joints"]] == NAMES
    m = node.next_state()
    st = d.status()  # the arm at rest: the newest message and the status agree
    assert all(abs(a - j["q"]) < 2e-3 for a, j in zip(m.position, st["joints"], strict=True)), (m, st)
    assert len(m.velocity) == len(m.effort) == 3 and m.header.stamp.sec > 1_700_000_000  # the system clock
    diag: list[DA] = []
    wait_until(lambda: bool(diag.extend(node.diag.take(N=10)) or diag), "a DiagnosticArray")
    s = diag[-1].status[0]
    values = {kv.key: kv.value for kv in s.values}
    assert s.name == "ndod" and values["state"] == d.status()["state"] and "all_homed" in values


def test_commands_stream_the_arm_and_their_end_brings_it_to_rest(ros):
    d, node = ros
    assert node.call("enable").success
    st = d.wait_state("HOLD")
    q0 = [j["q"] for j in st["joints"]]
    wait_until(lambda: node.matched(node.commands), "the commands' reader")
    target = q0[0] + 0.2
    n = 150  # a smooth ramp, then the target held, as a ROS controller publishes it
    path = [q0[0] + 0.2 * (3 * x * x - 2 * x**3) for x in (min(1.0, i / 100) for i in range(1, n + 1))]
    for i, y in enumerate(path):  # each setpoint after the next JointState (paced by the arm, not a clock)
        node.next_state()
        _command(node, NAMES, [y, q0[1], q0[2]])
        if i == 110:
            st = d.status()  # still streaming, on the target
            assert st["state"] == "STREAMING" and abs(st["joints"][0]["q"] - target) < 0.01, st["joints"][0]
    assert _stats(d)["commands_accepted"] >= n
    st = d.wait_status(lambda s: s["state"] == "HOLD", "the stream's end")  # no more setpoints: holdover
    st = d.wait_status(lambda s: max(abs(j["qd"]) for j in s["joints"]) < 0.05, "the arm at rest")
    assert abs(st["joints"][0]["q"] - target) < 0.01 and abs(st["joints"][2]["q"] - q0[2]) < 0.01


def _bad(hold: list[float]) -> list[tuple[str, list[str], list[float]]]:
    """(the reason counted, names, positions) of each bad message kind, from the held pose."""
    y, s, e = hold
    return [
        ("names", ["yaw", "shoulder", "wrist"], [y, s, e]),
        ("names", ["yaw", "shoulder"], [y, s]),  # one joint missing
        ("shape", NAMES, [y, s]),
        ("setpoint", NAMES, [math.nan, s, e]),
        ("setpoint", NAMES, [5.0, s, e]),  # beyond the yaw's limit
        ("setpoint", NAMES, [y + 0.3, s, e]),  # a step beyond streaming.max_step
    ]


def test_every_bad_message_is_refused_counted_and_moves_nothing(ros):
    d, node = ros
    hold = d.wait_state("HOLD")["hold_q"]
    for reason, names, q in _bad(hold):
        n = _refused(d, reason)
        _command(node, names, q)
        wait_until(lambda r=reason, n=n: _refused(d, r) > n, f"the {reason} refusal of {names} {q}")
        st = d.wait_state("HOLD")  # a stream begun for it is ended at once: the reference never moved
        refs = [j["q_ref"] for j in st["joints"]]
        assert st["hold_q"] == hold and max(abs(a - b) for a, b in zip(refs, hold, strict=True)) < 1e-9
    assert node.call("disable").success
    d.wait_state("IDLE")
    n = _refused(d, "state")
    _command(node, NAMES, hold)
    wait_until(lambda: _refused(d, "state") > n, "the wrong state's refusal")
    assert d.status()["state"] == "IDLE"
    rep = node.call("disable")  # IDLE already: the service says why, success false
    assert not rep.success and "disable" in rep.message


def test_a_joint_trajectory_message_is_loaded_and_run(ros):
    d, node = ros
    assert node.call("enable").success
    st = d.wait_state("HOLD")
    q0 = [j["q"] for j in st["joints"]]
    end = [q0[0] - 0.1, q0[1], q0[2] + 0.1]
    pts = [
        JTP([*q0], [0.0] * 3, [], [], Dur(0, 0)),
        JTP([*end], [0.0] * 3, [], [], Dur(1, 0)),
    ]
    wait_until(lambda: node.matched(node.trajectory), "the trajectory's reader")
    n = _stats(d)["trajectories_started"]
    node.trajectory.write(JT(Hdr(Stamp(0, 0), ""), NAMES, pts))
    d.wait_status(lambda s: s["state"] == "RUNNING" and s["trajectory"] == "ros2", "the trajectory running")
    st = d.wait_state("HOLD")
    assert _stats(d)["trajectories_started"] == n + 1
    assert all(abs(j["q"] - e) < 0.01 for j, e in zip(st["joints"], end, strict=True)), st["joints"]
    n = _refused(d, "names")
    node.trajectory.write(JT(Hdr(Stamp(0, 0), ""), ["a", "b", "c"], pts))
    wait_until(lambda: _refused(d, "names") > n, "a trajectory with other joints refused")
    assert until(lambda: d.status()["state"] == "HOLD", 1.0)


@pytest.mark.parametrize(
    "section, match",
    [
        ({"peers": ["10.0.0.7"]}, r"ros2\.peers: 10\.0\.0\.7 is not loopback"),
        ({"interface": "eth0"}, r"ros2\.interface: eth0 is not lo"),
        ({"joint_states": "joint_states"}, r"ros2\.joint_states: expected an absolute ROS 2 name"),
        ({"joint_commands": "/a b"}, r"ros2\.joint_commands"),
        ({"rate_hz": 2000}, r"ros2\.rate_hz"),
        ({"domain_id": 233}, r"ros2\.domain_id"),
        ({"interface": "lo'/><x"}, r"ros2\.interface: expected a network interface"),
    ],
)
def test_a_bad_ros2_section_is_refused_naming_the_key(section, match):
    with pytest.raises(ConfigError, match=match):
        parse_ros2(section)
    assert parse_ros2(None) is None and parse_ros2({}).interface == "lo"


def test_a_ros2_recording_decodes_into_the_rows_of_the_csv_recording(ros, tmp_path):
    """``ndoctl record FILE.mcap --ros2``: read back with mcap-ros2-support's own reader, its rows are the
    CSV recording's (over the cycles both recorded), and its /joint_states carry q, qd and tau."""
    import threading

    import numpy as np
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from ndoarm.cli.record import record
    from ndoarm.telemetry import COLUMNS, load_recording
    from ndoarm.telemetry.ros2mcap import load_ros2_mcap

    d, _ = ros
    out = {}

    def rec(name: str, ros2: bool) -> None:
        out[name] = record(d.sock, tmp_path / name, duration=1.0, ros2=ros2)

    threads = [threading.Thread(target=rec, args=a) for a in (("a.csv", False), ("b.mcap", True))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    csv, ros2 = load_recording(tmp_path / "a.csv"), load_ros2_mcap(tmp_path / "b.mcap")
    both = np.intersect1d(csv["k"], ros2["k"])
    assert len(both) >= 100, (len(csv["k"]), len(ros2["k"]))
    a, b = np.isin(csv["k"], both), np.isin(ros2["k"], both)
    for c in COLUMNS:  # the CSV's %.9g against the exact doubles
        np.testing.assert_allclose(ros2[c][b], csv[c][a], rtol=6e-9, atol=1e-300, err_msg=c)
    with (tmp_path / "b.mcap").open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        js = [m for *_, m in reader.iter_decoded_messages(topics=["/joint_states"])]
    assert len(js) == len(ros2["k"]) and list(js[0].name) == NAMES
    first = js[0]
    assert list(first.position) == [ros2[f"q{j}"][0] for j in (1, 2, 3)]
    assert list(first.effort) == [ros2[f"tau{j}"][0] for j in (1, 2, 3)]


def test_ndoctl_records_ros2_through_start_and_stop_and_refuses_it_for_csv(ros, tmp_path, capsys):
    from ndoarm.cli import main as ndoctl
    from ndoarm.telemetry.ros2mcap import load_ros2_mcap

    d, _ = ros
    assert ndoctl(d.ctl("record", "start", str(tmp_path / "r.mcap"), "--ros2")) == 0
    assert ndoctl(d.ctl("record", "stop")) == 0
    assert len(load_ros2_mcap(tmp_path / "r.mcap")["k"]) >= 1
    capsys.readouterr()
    assert ndoctl(d.ctl("record", "run", str(tmp_path / "r.csv"), "--ros2", "--duration", "0.1")) != 0
    assert "not a .mcap file" in capsys.readouterr().err


def test_the_qos_is_configurable_and_checked():
    c = parse_ros2({"reliability": "best_effort", "depth": 5})
    assert (c.reliability, c.depth) == ("best_effort", 5)
    with pytest.raises(ConfigError, match=r"ros2\.reliability"):
        parse_ros2({"reliability": "sometimes"})
    with pytest.raises(ConfigError, match=r"ros2\.depth"):
        parse_ros2({"depth": 0})


# --- found by a hostile review -------------------------------------------------------------------------


def test_commands_are_taken_only_when_the_config_says_so():
    """DDS has no access control: any process that reaches the domain could drive the arm. So ndod reads
    no command, trajectory or service unless ros2.commands (publishing needs nothing)."""
    from ndoarm.ros2.bridge import Ros2Bridge

    assert not parse_ros2({}).commands
    off = Ros2Bridge(parse_ros2({}), lambda *a: None, None, tuple(NAMES), None)
    on = Ros2Bridge(parse_ros2({"commands": True}), lambda *a: None, None, tuple(NAMES), None)
    assert off.inputs is None and on.inputs is not None


def test_topics_that_would_read_each_other_and_a_scope_id_in_a_peer_are_refused():
    with pytest.raises(ConfigError, match=r"ros2\.joint_commands: the topics must differ"):
        parse_ros2({"joint_commands": "/joint_states"})
    with pytest.raises(ConfigError, match=r"ros2\.peers: an IPv6 scope id"):
        parse_ros2({"peers": ['::1%x" Prune="true" y="<']})


def test_the_command_rate_is_bounded():
    from ndoarm.ros2.inputs import Inputs

    inp = Inputs(
        parse_ros2({"commands": True, "max_command_hz": 5}), None, tuple(NAMES), {"refused": {}}, None
    )
    assert [inp._admit() for _ in range(7)] == [True] * 5 + [False] * 2  # a burst of 5, then the bucket


def test_an_undecodable_sample_is_counted_and_every_input_goes_on(ros):
    """A JointState whose name is not UTF-8 (valid CDR otherwise) raised out of the reader's take() and
    ended the inputs' thread: no e-stop answered after it."""
    d, node = ros
    st = d.status()
    m = JS(Hdr(Stamp(0, 0), ""), ["ab"], [0.0], [], [])
    raw = bytearray(m.serialize())
    raw[raw.find(b"ab") : raw.find(b"ab") + 2] = b"\xff\xfe"
    m.serialize = lambda **_: bytes(raw)  # (what a node with a Latin-1 joint name sends)
    n = _refused(d, "undecodable")
    wait_until(lambda: node.matched(node.commands), "the commands' reader")
    node.commands.write(m)
    wait_until(lambda: _refused(d, "undecodable") > n, "the undecodable sample counted")
    rep = node.call("estop" if st["state"] != "FAULT" else "reset")
    assert rep.success, rep.message  # the services answer still
    d.wait_state("FAULT" if st["state"] != "FAULT" else "IDLE")
    assert node.call("reset").success or d.status()["state"] == "IDLE"
    d.wait_state("IDLE")


def test_a_command_never_joins_a_socket_clients_stream(ros):
    d, node = ros
    assert node.call("enable").success
    hold = d.wait_state("HOLD")["hold_q"]
    with Client(d.sock) as c:
        c.call("stream_begin")
        n = _refused(d, "state")
        _command(node, NAMES, [hold[0] + 0.01, hold[1], hold[2]])
        wait_until(lambda: _refused(d, "state") > n, "the command refused: another client's stream")
        st = d.status()
        assert st["state"] == "STREAMING" and st["streaming"]["received"] == 0
        c.call("stream_end")
    d.wait_state("HOLD")


def test_a_bad_first_setpoint_never_leaves_hold_and_a_refused_trajectory_loads_nothing(ros):
    d, node = ros
    hold = d.wait_state("HOLD")["hold_q"]
    n = _refused(d, "setpoint")
    _command(node, NAMES, [hold[0] + 0.3, hold[1], hold[2]])  # beyond max_step from the held pose
    wait_until(lambda: _refused(d, "setpoint") > n, "the far setpoint refused")
    st = d.status()
    assert st["state"] == "HOLD" and st["streaming"] is None  # no stream was begun for it
    wait_until(lambda: node.matched(node.trajectory), "the trajectory's reader")
    q0 = [j["q"] for j in st["joints"]]
    long = [JTP([*q0], [], [], [], Dur(0, 0)), JTP([q0[0] + 0.2, q0[1], q0[2]], [], [], [], Dur(6, 0))]
    node.trajectory.write(JT(Hdr(Stamp(0, 0), ""), NAMES, long))
    d.wait_status(lambda s: s["state"] == "RUNNING" and s["trajectory"] == "ros2", "the long one running")
    n = _refused(d, "state")
    short = [JTP([*q0], [], [], [], Dur(0, 0)), JTP([*q0], [], [], [], Dur(1, 0))]
    node.trajectory.write(JT(Hdr(Stamp(0, 0), ""), NAMES, short))
    wait_until(lambda: _refused(d, "state") > n, "the second refused while the first runs")
    with Client(d.sock) as c:
        listed = {t["name"]: t for t in c.call("list")}
    assert listed["ros2"]["duration_s"] > 5.0  # still the running one
    n = _refused(d, "shape")
    assert node.call("stop").success
    d.wait_state("HOLD")
    some_v = [JTP([*q0], [0.0, 0.0, 0.0], [], [], Dur(0, 0)), JTP([*q0], [], [], [], Dur(1, 0))]
    node.trajectory.write(JT(Hdr(Stamp(0, 0), ""), NAMES, some_v))
    wait_until(lambda: _refused(d, "shape") > n, "velocities on some points refused")


def test_the_ros2_recordings_sequence_wraps_past_32_bits(tmp_path):
    import numpy as np

    from ndoarm.telemetry import NCOL
    from ndoarm.telemetry.ros2mcap import Ros2McapWriter, load_ros2_mcap

    rows = np.zeros((2, NCOL))
    rows[:, 0] = [2**32 + 5, 2**32 + 6]  # after 49.7 days at 1 kHz
    w = Ros2McapWriter(tmp_path / "x.mcap", NAMES)
    w.write(rows)
    w.close()
    assert list(load_ros2_mcap(tmp_path / "x.mcap")["k"]) == [2**32 + 5, 2**32 + 6]


def test_a_publisher_that_stops_in_mid_motion_leaves_the_arm_near_its_last_setpoint(ros):
    """Found by a hostile review: a ramp of 0.045 rad per message that stops (a crashed ROS node) left
    the arm about 1 rad past its last setpoint (the stream's target goes on at its velocity until the
    holdover, then stops). The bridge lands its stream: silent for three of its intervals, it sends
    the last setpoint again at rest."""
    d, node = ros
    if d.status()["state"] == "IDLE":
        assert node.call("enable").success
    hold = d.wait_state("HOLD")["hold_q"]
    wait_until(lambda: node.matched(node.commands), "the commands' reader")
    last = hold[0]
    for i in range(1, 101):  # 6 mrad per JointState received
        node.next_state()
        last = hold[0] - 0.006 * i
        _command(node, NAMES, [last, hold[1], hold[2]])
    st = d.wait_status(lambda s: s["state"] == "HOLD", "the stream's end")
    st = d.wait_status(lambda s: max(abs(j["qd"]) for j in s["joints"]) < 0.05, "the arm at rest")
    drift = abs(st["joints"][0]["q"] - last)
    print(f"rest {drift * 1e3:.1f} mrad from the last setpoint; landed {_stats(d).get('streams_landed')}")
    # landed: 2.6 mrad here; unlanded, the stream's target went on for the holdover and the stop:
    # 72 mrad here (1 rad in the review's 4.5 rad/s case)
    assert drift < 0.025 and _stats(d)["streams_landed"] >= 1


def test_the_landing_waits_three_of_the_commands_own_intervals(monkeypatch):
    """A 30 Hz publisher is not landed between its commands once its interval is known (its first gap,
    then smoothed), only when it is silent for three of them."""
    from ndoarm.ros2 import inputs

    calls = []

    class Handler:
        sp_stream = 1

        def __call__(self, cmd, args, session=None):
            calls.append(cmd)
            return {"state": "STREAMING"} if cmd == "status" else {}

    clock = [100.0]
    monkeypatch.setattr(inputs.time, "monotonic", lambda: clock[0])
    counters = {"refused": {}, "commands_accepted": 0}
    inp = inputs.Inputs(parse_ros2({"commands": True}), Handler(), tuple(NAMES), counters, None)
    inp.my_stream = 1
    m = JS(Hdr(Stamp(0, 0), ""), NAMES, [0.0, 0.0, 0.0], [], [])
    for _ in range(5):
        inp.command(m)
        clock[0] += 0.033
        inp.land()
    assert calls.count("setpoint") == 5, calls  # no landing between them
    clock[0] += 3 * 0.033
    inp.land()
    assert calls.count("setpoint") == 6 and counters["streams_landed"] == 1
