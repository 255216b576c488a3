"""The cell file: its values in SI (:mod:`.spec`), the safe YAML reader with the line of every key
(:mod:`.loader`), the file's keys as pydantic models (:mod:`.models`), their validation and JSON
Schema (:mod:`.schema`), and the parser that converts a validated file to SI (:mod:`.parse`)."""

from robotpolish.cell.parse import load_cell, parse_cell
from robotpolish.cell.spec import (
    EXPORT_FORMATS,
    PATTERN_TYPES,
    Cell,
    Pose,
    SurfaceSpec,
)

__all__ = ["load_cell", "parse_cell", "Cell", "Pose", "SurfaceSpec", "EXPORT_FORMATS", "PATTERN_TYPES"]
