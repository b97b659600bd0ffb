"""Reference trajectories, pure: sources (the paper's sinusoid, waypoints, pre-sampled references),
waypoint files, spline interpolation, validation against the limits, quintic moves."""

from ndoarm.trajectory.files import check_waypoints, load_waypoints
from ndoarm.trajectory.quintic import at_rest, eval_quintic, quintic, stop_quintic, with_approach, with_stop
from ndoarm.trajectory.sources import Sampled, Sinusoid, TrajectoryError, Waypoints, sample_sinusoid
from ndoarm.trajectory.spline import sample_waypoints, spline
from ndoarm.trajectory.validate import validate

__all__ = [
    "Sampled",
    "Sinusoid",
    "TrajectoryError",
    "Waypoints",
    "at_rest",
    "check_waypoints",
    "eval_quintic",
    "load_waypoints",
    "quintic",
    "sample_sinusoid",
    "sample_waypoints",
    "spline",
    "stop_quintic",
    "validate",
    "with_approach",
    "with_stop",
]
