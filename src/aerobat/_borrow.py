"""Borrowed array views for the compiled kernel: the same arrays without their owner.

numba counts references to every array it copies (a call's arguments, a namedtuple's field, a
slice or row view): an atomic add on the array's ``meminfo`` and a subtract when the copy
dies. A borrowed view has a null ``meminfo``, so its counts, and those of every view made from
it, are a test against null. It is valid only while its owner lives: ``sim.rollout`` borrows
the Model, which its caller holds, and the Workspace it allocates, which it passes along as
well so that it lives until the steps return; it returns no borrowed array
(docs/performance.md, "second pass": the counts had been 45 % of a step).
"""

from __future__ import annotations

from numba import types
from numba.core import cgutils
from numba.extending import intrinsic


def _borrow(context, builder, ty, value):
    if isinstance(ty, types.Array):
        view = cgutils.create_struct_proxy(ty)(context, builder, value=value)
        view.meminfo = cgutils.get_null_value(view.meminfo.type)
        view.parent = cgutils.get_null_value(view.parent.type)
        return view._getvalue()
    if isinstance(ty, types.BaseTuple):
        for i, item in enumerate(ty.types):
            value = builder.insert_value(
                value, _borrow(context, builder, item, builder.extract_value(value, i)), i
            )
        return value
    return value


def _borrowable(ty) -> bool:
    """Arrays, and tuples of arrays, numbers and such tuples: the result is a new reference to
    numba, so a leaf it counts (a list, a string) would be released once too often."""
    if isinstance(ty, (types.Array, types.Number, types.Boolean)):
        return True
    return isinstance(ty, types.BaseTuple) and all(_borrowable(t) for t in ty.types)


def _owns_arrays(ty) -> bool:
    if isinstance(ty, types.Array):
        return True
    return isinstance(ty, types.BaseTuple) and any(_owns_arrays(t) for t in ty.types)


@intrinsic
def borrowed(typingctx, value):
    """``value`` (an array, or a (named) tuple of arrays, numbers and such tuples, e.g. a Model
    or a Workspace) with every array a view without an owner: null meminfo and parent, the same
    type, data, shape and strides. Valid only while the owner of ``value``'s arrays lives.
    Anything else (a list, a string in the tuple) is a typing error."""
    if not (_owns_arrays(value) and _borrowable(value)):
        return None

    def codegen(context, builder, signature, args):
        return _borrow(context, builder, value, args[0])

    return value(value), codegen
