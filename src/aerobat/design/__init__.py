"""KS designs as data: schema, validation and loading."""

from aerobat.design.identity import digest, digest_matches, legacy_digest
from aerobat.design.loader import (
    as_design,
    design_from_dict,
    design_path,
    load_design,
    shipped_designs,
)
from aerobat.design.schema import (
    GROUND,
    Design,
    DesignError,
    Reference,
    mirror_design,
    tree_order,
)
from aerobat.design.schema_doc import schema_reference

__all__ = [
    "GROUND",
    "Design",
    "DesignError",
    "Reference",
    "as_design",
    "design_from_dict",
    "design_path",
    "digest",
    "digest_matches",
    "legacy_digest",
    "load_design",
    "mirror_design",
    "schema_reference",
    "shipped_designs",
    "tree_order",
]
