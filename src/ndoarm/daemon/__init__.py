"""ndod: the control loop (``loop``), its configuration, joint feedback, motion, stored plans, and the
service process that serves the control socket (``service``, ``link``)."""

from ndoarm.daemon.config import DaemonConfig, load_config
from ndoarm.daemon.loop import Daemon, Request, RequestError

__all__ = ["Daemon", "DaemonConfig", "Request", "RequestError", "load_config"]
