"""usps: UAV slung-payload dynamics and controllers, derived symbolically and generated as C."""

__version__ = "0.1.0"


def __getattr__(name):
    # lazy: the derivation imports usps.spec from a source tree that has no compiled extensions
    if name == "Controller":
        from usps.controller import Controller

        return Controller
    raise AttributeError(f"module 'usps' has no attribute {name!r}")
