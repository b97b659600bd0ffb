"""The ROS 2 message types ndod speaks, as DDS types (Cyclone DDS's Python IDL), written from the ROS
message definitions (builtin_interfaces, std_msgs, sensor_msgs, diagnostic_msgs, trajectory_msgs,
std_srvs). A ROS 2 type ``pkg/msg/Type`` is the DDS type ``pkg::msg::dds_::Type_`` on the DDS topic
``rt/<name>``; a service ``/name`` is two topics, ``rq/<name>Request`` and ``rr/<name>Reply``, whose
samples rmw_cyclonedds prefixes with a request header (the client's GUID, 8 bytes, and a sequence number).
CDR, plain (XCDR1): what rmw_cyclonedds writes and reads.
"""

from dataclasses import dataclass

from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import float64, int32, int64, sequence, uint8, uint32, uint64


def dds_topic(name: str) -> str:
    """A ROS 2 topic's DDS topic: /joint_states -> rt/joint_states."""
    return "rt/" + name.lstrip("/")


def dds_service(name: str) -> tuple[str, str]:
    """A ROS 2 service's request and reply topics: /ndod/enable -> rq/ndod/enableRequest, rr/...Reply."""
    n = name.lstrip("/")
    return f"rq/{n}Request", f"rr/{n}Reply"


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32
    nanosec: uint32


@dataclass
class Duration(IdlStruct, typename="builtin_interfaces::msg::dds_::Duration_"):
    sec: int32
    nanosec: uint32


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str


@dataclass
class JointState(IdlStruct, typename="sensor_msgs::msg::dds_::JointState_"):
    header: Header
    name: sequence[str]
    position: sequence[float64]
    velocity: sequence[float64]
    effort: sequence[float64]


@dataclass
class KeyValue(IdlStruct, typename="diagnostic_msgs::msg::dds_::KeyValue_"):
    key: str
    value: str


@dataclass
class DiagnosticStatus(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticStatus_"):
    level: uint8  # ROS `byte`: OK 0, WARN 1, ERROR 2, STALE 3
    name: str
    message: str
    hardware_id: str
    values: sequence[KeyValue]


@dataclass
class DiagnosticArray(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticArray_"):
    header: Header
    status: sequence[DiagnosticStatus]


@dataclass
class JointTrajectoryPoint(IdlStruct, typename="trajectory_msgs::msg::dds_::JointTrajectoryPoint_"):
    positions: sequence[float64]
    velocities: sequence[float64]
    accelerations: sequence[float64]
    effort: sequence[float64]
    time_from_start: Duration


@dataclass
class JointTrajectory(IdlStruct, typename="trajectory_msgs::msg::dds_::JointTrajectory_"):
    header: Header
    joint_names: sequence[str]
    points: sequence[JointTrajectoryPoint]


@dataclass
class TriggerRequest(IdlStruct, typename="std_srvs::srv::dds_::Trigger_Request_"):
    guid: uint64  # rmw_cyclonedds' request header (cdds_request_header_t: the client, its request's number)
    seq: int64
    structure_needs_at_least_one_member: uint8  # (an empty ROS message's one member)


@dataclass
class TriggerResponse(IdlStruct, typename="std_srvs::srv::dds_::Trigger_Response_"):
    guid: uint64  # the request's header, echoed: the client matches its reply by it
    seq: int64
    success: bool
    message: str


OK, WARN, ERROR, STALE = 0, 1, 2, 3


def stamp(t: float) -> Time:
    """Seconds -> builtin_interfaces/Time (t >= 0)."""
    sec = int(t)
    return Time(sec, min(999_999_999, round((t - sec) * 1e9)))


def seconds(d: Time | Duration) -> float:
    return d.sec + d.nanosec * 1e-9
