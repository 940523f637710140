"""Layer 3, simulation and control objects: ``run`` (``simulate`` and its ``Result``), ``controller`` (the generated
controller stepped from any loop) and ``reference`` (the independent NumPy model of the same loop, which imports
nothing but ``usps.spec``). Built on layers 1 and 2.
"""

from usps.sim.run import Result, simulate

__all__ = ["Result", "simulate"]
