"""usps: UAV slung-payload dynamics and controllers, derived symbolically and generated as C."""

__version__ = "0.1.0"
