"""Analysis: realized tool wear, surface covering and removal from tool poses over time (docs/design.md §5).

The paper proves its patterns on the ideal path with ``u`` proportional to time; what the part
gets is the robot's timed motion. Everything here starts from a :class:`ToolMotion` (tool centre
point and tool axis per time sample, world frame), made either from the ideal toolpath or from
forward kinematics of a timed joint trajectory, so the same figures measure both.

- :mod:`.motion`: :class:`ToolMotion`, and :func:`pattern_coordinates`, which projects each
  polishing sample onto its pass to recover the pattern coordinates ``(U1, U2)``.
- :mod:`.densities`: the kinematic model (the paper's, §3–4): tool-wear and covering densities
  of ``(U1, U2)`` over the steady state, beside the analytic ones.
- :mod:`.contact`: the contact model (beyond the paper): elastic foundation contact of the
  abrasive cylinder on a grid of the real surface, Preston removal and the tool-wear profile.
- :mod:`.summary`: :func:`analyse` (both models on one motion) and :func:`advice`.
- :mod:`.table`: the comparison table of several analyses (``robotpolish compare``).

The figures of an analysis are drawn by :mod:`robotpolish.outputs.figures`. Units: SI inside (m, s).
"""

from robotpolish.analysis.contact import ContactMap, ContactModel, SurfaceGrid, contact_map, surface_grid
from robotpolish.analysis.densities import (
    COVER_BINS_PER_FEED,
    IDEAL_TOLERANCE,
    MARGIN,
    WEAR_BINS_PER_R,
    KinematicDensities,
    kinematic_densities,
    steady_range,
)
from robotpolish.analysis.motion import PatternCoordinates, ToolMotion, pattern_coordinates
from robotpolish.analysis.summary import (
    COVERING_CV_LIMIT,
    PROPORTIONALITY_LIMIT,
    STRIPE_LIMIT,
    WEAR_CV_LIMIT,
    Advice,
    Analysis,
    advice,
    advise,
    analyse,
    ideal_contact_map,
    ideal_motion,
    triangular_feeds,
    with_ideal,
)
from robotpolish.analysis.table import COMPARE_COLUMNS, analysis_row, compare_table

__all__ = [
    "COMPARE_COLUMNS", "COVER_BINS_PER_FEED", "COVERING_CV_LIMIT", "IDEAL_TOLERANCE", "MARGIN",
    "PROPORTIONALITY_LIMIT", "STRIPE_LIMIT", "WEAR_BINS_PER_R", "WEAR_CV_LIMIT",
    "Advice", "Analysis", "ContactMap", "ContactModel", "KinematicDensities", "PatternCoordinates", "SurfaceGrid",
    "ToolMotion", "advice", "advise", "analyse", "analysis_row", "compare_table", "contact_map", "ideal_motion",
    "kinematic_densities", "pattern_coordinates", "triangular_feeds",
    "steady_range", "surface_grid", "ideal_contact_map", "with_ideal",
]
