"""The cell file: its values (:mod:`.spec`), the safe YAML reader with the line of every key
(:mod:`.loader`) and the parser that checks every key and converts to SI (:mod:`.parse`)."""

from robotpolish.cell.parse import load_cell, parse_cell
from robotpolish.cell.spec import (
    EXPORT_FORMATS,
    PATTERN_TYPES,
    Cell,
    Pose,
    SurfaceSpec,
)

__all__ = ["load_cell", "parse_cell", "Cell", "Pose", "SurfaceSpec", "EXPORT_FORMATS", "PATTERN_TYPES"]
