"""A design's identity: the one digest every results file records (``design_sha256``).

One home for the number (STYLE.md, "One home per quantity"): the gain files
(:mod:`aerobat.gains`), the optimisation run folders (``run.json``), the pipeline's stage keys
and ``summary.json``, and the solver's caches (:mod:`aerobat.sim`) all call :func:`digest`, so
that one design has one digest wherever it is written::

    digest(design) = SHA-256 of the canonical JSON of design.model_dump(mode="json")
                     (keys sorted, no spaces: independent of the schema's field order)

That is the pipeline's digest since it was first written (``stages.digest``), so a pipeline
results folder keeps its keys. Gain files and optimisation run folders written before carry
:func:`legacy_digest` (the SHA-256 of pydantic's ``model_dump_json()``, in field order); their
readers accept either (:func:`digest_matches`), and write the current one.
"""

from __future__ import annotations

import hashlib
import json

from aerobat.design.schema import Design


def digest(design: Design) -> str:
    """The SHA-256 (64 hex digits) of the validated design's canonical JSON (module docstring):
    equal designs, equal digests."""
    text = json.dumps(design.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def legacy_digest(design: Design) -> str:
    """The digest gain files and optimisation run folders recorded before :func:`digest`
    (SHA-256 of ``model_dump_json()``): read, never written."""
    return hashlib.sha256(design.model_dump_json().encode()).hexdigest()


def digest_matches(recorded, design: Design) -> bool:
    """Whether a file's recorded ``design_sha256`` names this design: its :func:`digest` or,
    for files written before, its :func:`legacy_digest`."""
    return recorded == digest(design) or recorded == legacy_digest(design)
