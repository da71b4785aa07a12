"""Plant simulation for the 2-DOF planar direct-drive arm.

Modules:

- :mod:`sim.model`    analytic Euler-Lagrange model (Table 1 of the paper), RK4.
- :mod:`sim.arm`      pymunk rigid-body model of the same arm.
- :mod:`sim.protocol` the CAN protocol, loaded from ``firmware/protocol/nsmc_arm.dbc``.
- :mod:`sim.drive`    emulated ODrive-like drives as CAN nodes on a python-can bus.
- :mod:`sim.plant`    arm + drives, stepped in simulated time or in real time.
- :mod:`sim.bench`    validation and cost benchmark (``python -m sim.bench``).

See ``docs/plant.md``.
"""

from sim.model import ArmParams

__all__ = ["ArmParams"]
