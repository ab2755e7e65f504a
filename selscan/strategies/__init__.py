"""ROI selection strategies, registered by name in :mod:`selscan.selection`.

- :mod:`selscan.strategies.base`: the interface every strategy implements (map, request,
  selected regions, selection) and ``plan_selected``, the common last step of a rule;
- :mod:`selscan.strategies.paper`: the paper's section III.B rule (``paper``);
- :mod:`selscan.strategies.range_image`: the coarse scan as a pan/tilt grid of cells;
- :mod:`selscan.strategies.range_cues`: silhouettes, depth steps and creases of that grid;
- :mod:`selscan.strategies.scaled_creases`: creases over a baseline the range noise cannot
  bend, so that a fine level still finds them;
- :mod:`selscan.strategies.thin_parts`: thin parts between the grid's columns that coarse
  rows shot at the fine pan step hit (``thin_parts``);
- :mod:`selscan.strategies.hidden_parts`: parts between two coarse rows that the coarse
  stage's probe columns hit (``hidden_parts``);
- :mod:`selscan.strategies.map_cues`: cues of the GNG map (edges long against their angular
  separation, node curvature) drawn onto the same grid;
- :mod:`selscan.strategies.cell_regions`: flagged cells -> connected regions -> fine windows;
- :mod:`selscan.strategies.range_cue_options`: the options the range-cue rules share, and how
  they plan their cells;
- :mod:`selscan.strategies.curvature_cues`: the PCA surface variation of each cell's
  neighbourhood, kept where it is local and no edge cue lies near;
- :mod:`selscan.strategies.band_plan`: fine windows drawn on the fine grid itself (sub-cell
  bands and widened cells, cut into rectangles);
- :mod:`selscan.strategies.row_bands`: silhouettes and depth steps placed to the fine step by
  the coarse rows shot at it, so their cells are rescanned only in a band round the edge
  (``row_bands``);
- :mod:`selscan.strategies.directed_margins`: cells widened by the margin only toward the
  neighbour their edge cue points at (``directed_margin``);
- :mod:`selscan.strategies.range_edges`, :mod:`selscan.strategies.gng_edges`,
  :mod:`selscan.strategies.refine_edges`, :mod:`selscan.strategies.curvature`
  (``refine_curvature``) and :mod:`selscan.strategies.bands` (``refine_bands``): the range-cue
  rules;
- :mod:`selscan.strategies.gng_curvature`: ``refine_edges`` plus the curvature of a converged
  GNG map spread over its nodes' Voronoi cells (``gng_curvature``).
"""
