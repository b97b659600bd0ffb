"""The offline simulator (no CAN): closed-loop runs of the very controller objects the daemon runs,
continuous and sampled, their metrics, and the paper's comparison with its tables and figures."""

from ndoarm.offline.compare import default_controllers, format_table, run_comparison, stderr_progress
from ndoarm.offline.metrics import metrics
from ndoarm.offline.scenario import MODES, Scenario, SimSetup, load_setup, parse_scenario
from ndoarm.offline.simulate import simulate
from ndoarm.offline.trace import Trace

__all__ = [
    "MODES",
    "Scenario",
    "SimSetup",
    "Trace",
    "default_controllers",
    "format_table",
    "load_setup",
    "metrics",
    "parse_scenario",
    "run_comparison",
    "simulate",
    "stderr_progress",
]
