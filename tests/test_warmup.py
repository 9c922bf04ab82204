"""The warm-up (``python -m aerobat.warmup``, run by ``make test`` before pytest) compiles the
rollout for the types a packed design has, without packing one."""

from __future__ import annotations

import numba as nb
import pytest

from aerobat import sim as S
from aerobat.design import load_design
from aerobat.design.settings import Settings
from aerobat.warmup import model_type

DESIGNS = (
    "mimic",
    "ks7",
    "examples/designs/oneloop.toml",
    "tests/data/designs/new_user_two_fourbars.toml",
)


@pytest.mark.parametrize("design", DESIGNS)
def test_the_warm_up_compiles_for_the_type_of_every_packed_design(design):
    packed = S.pack_model(load_design(design), Settings())
    assert nb.typeof(packed.model) == model_type()


def compiled_copies(dispatcher) -> int:
    """The signatures numba's cache holds for a compiled function (from every process that
    used this cache folder)."""
    return len(dispatcher._cache._cache_file._load_index())


def test_the_cache_holds_one_compiled_rollout_after_flights_of_every_kind_of_caller():
    from aerobat.flight import simulate
    from aerobat.integrate import evaluate_terms, state_derivative

    p = S.pack_model(load_design("mimic"), Settings())
    S.rollout(p.model, p.y0, p.r0, p.q1_0, p.dt, 2, 1, 0.0, True)
    simulate("mimic", Settings().with_overrides(sim={"t_end_s": 0.002}))
    evaluate_terms(p.model, p.y0, p.r0, p.q1_0)
    # an omitted default argument or a literal constant would add a second compiled copy of
    # the whole rollout (aerobat.dynamics.BOTH)
    assert compiled_copies(S.rollout) == 1
    assert compiled_copies(state_derivative) == 1
