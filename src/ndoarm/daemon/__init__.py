"""ndod: the control loop (``loop`` with ``requests``, ``pacing``, ``api``), its configuration, joint
feedback, motion, safety, timing, stored plans, and the service process that serves the control socket
(``service``, ``server``, ``link``); ``main`` is the ``ndod`` entry point."""

from ndoarm.daemon.config import DaemonConfig, load_config
from ndoarm.daemon.errors import RequestError
from ndoarm.daemon.loop import Daemon
from ndoarm.daemon.requests import Request

__all__ = ["Daemon", "DaemonConfig", "Request", "RequestError", "load_config"]
