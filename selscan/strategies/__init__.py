"""ROI selection strategies beyond the paper's rule, registered in :mod:`selscan.selection`.

- :mod:`selscan.strategies.range_image`: the coarse scan as a pan/tilt grid of cells;
- :mod:`selscan.strategies.range_cues`: silhouettes, depth steps and creases of that grid;
- :mod:`selscan.strategies.map_cues`: cues of the GNG map (edges long against their angular
  separation, node curvature) drawn onto the same grid;
- :mod:`selscan.strategies.cell_regions`: flagged cells -> connected regions -> fine windows;
- :mod:`selscan.strategies.range_edges` and :mod:`selscan.strategies.gng_edges`: the rules.
"""
