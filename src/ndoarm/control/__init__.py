"""Control laws: the nonlinear disturbance observer, sliding surfaces, switching functions, and the
NDO-BGFTSMC controller with its ablations behind one interface (see controllers.py)."""

from ndoarm.control.controllers import ArmState, Controller, RefSample, make_controller

__all__ = ["ArmState", "Controller", "RefSample", "make_controller"]
