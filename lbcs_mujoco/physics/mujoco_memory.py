"""Where a compiled kernel finds MuJoCo in memory: the C address of `mj_step`, an mjModel's
and an mjData's, and the offsets the contact scan reads (kernels/substeps.py).

    layout = step_layout(model, data)     # int64 (substeps.LAYOUT,), or None

The offsets come from MuJoCo's own description of its structs (`mujoco.introspect`), laid out
by ctypes as the C compiler lays them out, and are then checked against the Python bindings'
views of the same data (`data.ncon`, `data.contact.geom` and its stride); any mismatch, a
missing library or a missing field gives None, and the caller keeps stepping from Python.
"""

from __future__ import annotations

import ctypes
import functools
from pathlib import Path

import numpy as np

from ..kernels.substeps import (
    CONTACT_AT,
    CONTACT_SIZE,
    DATA,
    GEOM_AT,
    LAYOUT,
    MJ_STEP,
    MODEL,
    NCON_AT,
)
from ._mujoco import mujoco

_SCALARS = {"int": ctypes.c_int, "mjtNum": ctypes.c_double, "mjtSize": ctypes.c_uint64,
            "size_t": ctypes.c_size_t, "uintptr_t": ctypes.c_size_t,
            "mjtBool": ctypes.c_ubyte, "mjtByte": ctypes.c_ubyte, "float": ctypes.c_float}


def _ctype(node: object, structs: dict) -> type:
    """The ctypes type of an introspect type node (scalars, arrays, pointers, structs)."""
    from mujoco.introspect import ast_nodes

    if isinstance(node, ast_nodes.PointerType):
        return ctypes.c_void_p
    if isinstance(node, ast_nodes.ArrayType):
        inner = _ctype(node.inner_type, structs)
        for extent in reversed(node.extents):
            inner = inner * extent
        return inner
    if node.name in _SCALARS:
        return _SCALARS[node.name]
    return _struct(node.name, structs, None)


_LAYOUTS: dict[tuple[str, str | None], type] = {}  # the structs built so far


def _struct(name: str, structs: dict, last: str | None) -> type:
    """A ctypes.Structure of MuJoCo's struct `name`, up to and including field `last` (all
    fields when None)."""
    if (name, last) in _LAYOUTS:
        return _LAYOUTS[name, last]
    fields = []
    for field in structs[name].fields:
        fields.append((field.name, _ctype(field.type, structs)))
        if field.name == last:
            break
    layout = type(name, (ctypes.Structure,), {"_fields_": fields})
    _LAYOUTS[name, last] = layout
    return layout


@functools.cache
def _library_step() -> int | None:
    """The address of `mj_step` in the MuJoCo library the bindings loaded."""
    folder = Path(mujoco.__file__).parent
    found = sorted(folder.glob("libmujoco.so*")) + sorted(folder.glob("libmujoco*.dylib"))
    if not found:
        return None
    try:
        library = ctypes.CDLL(str(found[0]))
        return ctypes.cast(library.mj_step, ctypes.c_void_p).value
    except (OSError, AttributeError):
        return None


def step_layout(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray | None:
    """The layout array for `step_until_collision` (module docstring), or None. `data`
    must hold at least one contact (a car's wheels on the ground, after mj_forward), so
    that the contact offsets can be checked."""
    step = _library_step()
    if step is None or data.ncon < 1:
        return None
    try:
        from mujoco.introspect.structs import STRUCTS

        header = _struct("mjData", STRUCTS, "contact")
        contact = _struct("mjContact", STRUCTS, None)
    except (ImportError, KeyError, AttributeError, TypeError):
        return None
    ncon_at, contact_at = header.ncon.offset, header.contact.offset
    address = data._address
    found_ncon = ctypes.c_int.from_address(address + ncon_at).value
    found_contact = ctypes.c_void_p.from_address(address + contact_at).value
    geoms = data.contact.geom
    first = data.contact.dist.ctypes.data  # dist is an mjContact's first field
    if (found_ncon != data.ncon or found_contact != first
            or geoms.strides[0] != ctypes.sizeof(contact)
            or geoms.ctypes.data - first != contact.geom.offset
            or geoms.strides[1] != ctypes.sizeof(ctypes.c_int)):
        return None
    layout = np.zeros(LAYOUT, dtype=np.int64)
    layout[MJ_STEP], layout[MODEL], layout[DATA] = step, model._address, address
    layout[NCON_AT], layout[CONTACT_AT] = ncon_at, contact_at
    layout[CONTACT_SIZE], layout[GEOM_AT] = ctypes.sizeof(contact), contact.geom.offset
    layout.setflags(write=False)
    return layout
