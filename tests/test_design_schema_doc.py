"""The schema reference (docs/design-schema.md) is generated from the models and cannot drift."""

from __future__ import annotations

import inspect
import types
from pathlib import Path
from typing import Literal, Union, get_args, get_origin

from pydantic import BaseModel, Field

from aerobat.design import schema_reference
from aerobat.design.schema import Design, check_design
from aerobat.design.schema_doc import constraint_text, default_text, field_type, type_name
from aerobat.design.settings import Settings

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "docs" / "design-schema.md"


def _models(root: type[BaseModel]) -> list[type[BaseModel]]:
    """Every model reachable from ``root`` through its fields' annotations."""
    found, todo = [], [root]
    while todo:
        model = todo.pop()
        if model in found:
            continue
        found.append(model)
        for field in model.model_fields.values():
            stack = [field.annotation]
            while stack:
                tp = stack.pop()
                if inspect.isclass(tp) and issubclass(tp, BaseModel):
                    todo.append(tp)
                stack.extend(getattr(tp, "__args__", ()))
    return found


def _is_table(annotation) -> bool:
    """A model, or a model or None (an optional table such as ``[reference]``)."""
    union = get_origin(annotation) in (Union, types.UnionType)
    options = [a for a in get_args(annotation) if a is not type(None)] if union else [annotation]
    return len(options) == 1 and inspect.isclass(options[0]) and issubclass(options[0], BaseModel)


def test_the_committed_reference_is_what_the_code_generates():
    assert COMMITTED.read_text(encoding="utf-8") == schema_reference(), (
        "docs/design-schema.md is out of date: run `make schema-doc` and commit it"
    )


def test_every_key_has_a_description_and_a_row_in_the_reference():
    text = schema_reference()
    for root in (Design, Settings):
        for model in _models(root):
            assert inspect.getdoc(model), f"{model.__name__} has no docstring"
            for key, field in model.model_fields.items():
                if _is_table(field.annotation):
                    continue  # a sub-table: documented by its model's docstring
                assert field.description, f"{model.__name__}.{key} has no Field(description=...)"
                as_row, as_table = f"| `{key}` |", (f"`[{key}", f"`[[{key}]]`")
                assert as_row in text or any(h in text for h in as_table), key


def test_every_table_of_a_design_file_has_a_heading():
    text = schema_reference()
    for heading in (
        "[design]",
        "[lengths.NAME]",
        "[fdcs.NAME]",
        "[stationary.NAME]",
        "[links.NAME]",
        "[joints]",
        "[[loops]]",
        "[[cranks]]",
        "[assembly]",
        "[wing]",
        "[[rods]]",
        "[physical]",
        "[planform.humerus]",
        "[sim]",
    ):
        assert f"### `{heading}`" in text, heading


def test_the_cross_table_rules_are_check_designs_docstring():
    text = schema_reference()
    bullets = [ln[2:] for ln in inspect.getdoc(check_design).splitlines() if ln.startswith("- ")]
    assert len(bullets) >= 8
    for first_line in bullets:
        assert first_line.split(";")[0] in text


def test_types_defaults_and_constraints_read_as_written():
    class Example(BaseModel):
        a_mm: float = Field(gt=0)
        b: tuple[float, ...] = (1.0, 2.0)
        c: Literal["x", "y"] = "x"
        d: float | None = None
        e: dict[str, float] = Field(default_factory=dict)
        f: str = Field(min_length=1, pattern=r"^[A-Za-z][A-Za-z0-9_]*$")
        g: list[int] = Field([1], min_length=1, max_length=2)

    fields = Example.model_fields
    assert (type_name(fields["a_mm"].annotation), default_text(fields["a_mm"])) == (
        "number",
        "required",
    )
    assert constraint_text(fields["a_mm"]) == "> 0"
    assert type_name(fields["b"].annotation) == "list of number"
    assert default_text(fields["b"]) == "`[1, 2]`"
    assert type_name(fields["c"].annotation) == '`"x"` or `"y"`'
    assert (type_name(fields["d"].annotation), default_text(fields["d"])) == (
        "number (optional)",
        "unset",
    )
    assert (type_name(fields["e"].annotation), default_text(fields["e"])) == (
        "table: string = number",
        "empty",
    )
    assert (field_type(fields["f"]), constraint_text(fields["f"])) == ("name", "")
    assert constraint_text(fields["g"]) == "at least 1 entry, at most 2"
