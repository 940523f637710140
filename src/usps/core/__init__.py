"""Layer 2, the C core: ``bindings`` calls the generated C (compiled by ``_build_ffi`` into ``usps._cusps`` and
``usps._cusps_single``) from NumPy, packing the settings of layer 1 into the C structs.
"""
