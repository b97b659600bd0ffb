"""One closed-loop run of the offline simulator, as arrays."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(slots=True)
class Trace:
    """One closed-loop run. Arrays of shape (N,) or (N, 3), logged at the controller's sample instants
    (sampled) or at every RK4 step (continuous). D is the true lumped disturbance of eq. 3,
    D = M0 qdd + C0 qd + G0 - tau, evaluated on the true state."""

    controller: str
    mode: str
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    q_ref: np.ndarray
    qd_ref: np.ndarray
    tau: np.ndarray
    dhat: np.ndarray
    D: np.ndarray
    s: np.ndarray
    has_observer: bool
    wall_s: float
    contacts: list[tuple[float, int, float]] = field(default_factory=list)  # (t, joint, residual), 8j
