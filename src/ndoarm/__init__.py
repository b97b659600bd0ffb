"""ndoarm: NDO-BGFTSMC control of a 3-DOF arm over CAN."""

__version__ = "0.1.0"
