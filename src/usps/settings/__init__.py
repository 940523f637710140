"""Layer 1, the settings a run is made of: validated, plain values, no C.

``config`` (the plant's parameters, the gains, the sinusoid reference, ``SimConfig``), ``flight`` (the flight-like
loop's tables, built from ``usps.spec.SETTINGS``), ``trajectory`` (waypoint references) and ``scenarios`` (TOML
scenarios and overrides by name). Imports only ``usps.spec`` and ``usps.validate`` from below.
"""
