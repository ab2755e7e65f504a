"""selscan: selective 3D scanning with Growing Neural Gas.

The algorithms (GNG, NG, normalisation, ROI detection, planning, merge, metrics) as pure
computation on numpy arrays. No device I/O lives here.
"""

__version__ = "0.1.0"
