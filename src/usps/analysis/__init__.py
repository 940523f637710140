"""Layer 4, analysis of runs: ``metrics`` (settling, overshoot, swing, effort), ``report`` (the paper's figures and
its claims checked), ``plots`` (figures and animations) and ``sweep`` (Monte Carlo and grid sweeps, threads or Dask).
Built on the layers below; the CLI (``usps.cli``) sits above.
"""
