"""The native physics callback: one process-global ``mjcb_control`` dispatcher compiled by numba.

MuJoCo calls it from ``mj_step``/``mj_forward`` (and from ``mujoco.batch`` / ``mujoco.rollout`` worker
threads with the GIL released) as a C function ``void(const mjModel*, mjData*)``. It reads the two
parameter vectors from the model's first two custom numerics and keeps every simulation's controller
state in that simulation's own ``mjData.userdata``, so any number of simulations, in any threads,
never interfere. Models not built by drone_nav (no magic number in numeric 0) are left untouched.

Struct offsets come from :mod:`mujoco.introspect` and are checked against live arrays at import.
"""

from __future__ import annotations

import ctypes
import math
from typing import Any

import mujoco
import numba
from llvmlite import ir
from mujoco.introspect import ast_nodes, structs
from numba import types
from numba.extending import intrinsic

from drone_nav.control import layout as L
from drone_nav.control.step import physics_step

# ---- struct layout from mujoco.introspect ----------------------------------------------------------
_PRIMITIVES = {
    "mjtNum": 8, "double": 8, "float": 4, "int": 4, "unsigned int": 4, "mjtSize": 8, "size_t": 8,
    "uintptr_t": 8, "uint64_t": 8, "int64_t": 8, "mjtBool": 1, "mjtByte": 1, "char": 1,
    "unsigned char": 1,
}


def _size_align(t: Any) -> tuple[int, int]:
    if isinstance(t, ast_nodes.PointerType):
        return 8, 8
    if isinstance(t, ast_nodes.ArrayType):
        size, align = _size_align(t.inner_type)
        return size * math.prod(t.extents), align
    if isinstance(t, ast_nodes.AnonymousStructDecl):
        _, size, align = _layout(t.fields)
        return size, align
    if isinstance(t, ast_nodes.ValueType):
        if t.name in _PRIMITIVES:
            return _PRIMITIVES[t.name], _PRIMITIVES[t.name]
        if t.name in structs.STRUCTS:
            _, size, align = _layout(structs.STRUCTS[t.name].fields)
            return size, align
        if t.name.startswith("mjt"):  # enums are ints
            return 4, 4
    raise TypeError(f"drone_nav.control.native: unknown C type {t!r} in mujoco.introspect")


def _layout(fields: Any) -> tuple[dict[str, int], int, int]:
    offset, align, offsets = 0, 1, {}
    for f in fields:
        size, a = _size_align(f.type)
        offset = (offset + a - 1) // a * a
        offsets[f.name] = offset
        offset += size
        align = max(align, a)
    return offsets, (offset + align - 1) // align * align, align


_D = _layout(structs.STRUCTS["mjData"].fields)[0]
_M = _layout(structs.STRUCTS["mjModel"].fields)[0]
D_TIME, D_NCON = _D["time"], _D["ncon"]
D_QPOS, D_QVEL, D_CTRL, D_XFRC, D_USERDATA = (
    _D["qpos"], _D["qvel"], _D["ctrl"], _D["xfrc_applied"], _D["userdata"])
M_NNUMERIC, M_NUSERDATA, M_NUMERIC_ADR, M_NUMERIC_DATA = (
    _M["nnumeric"], _M["nuserdata"], _M["numeric_adr"], _M["numeric_data"])


def _check_offsets() -> None:
    """Compare every derived offset with a live MjModel/MjData (raises ImportError on mismatch)."""
    m = mujoco.MjModel.from_xml_string(
        '<mujoco><size nuserdata="3"/><custom><numeric name="a" data="1 2"/><numeric name="b" data="3"/>'
        '</custom><worldbody><geom type="plane" size="1 1 .1"/><body pos="0 0 .05"><freejoint/>'
        '<geom size=".1"/><site name="s"/></body></worldbody>'
        '<actuator><motor site="s" gear="0 0 1 0 0 0"/></actuator></mujoco>')
    d = mujoco.MjData(m)
    d.time = 0.125
    mujoco.mj_forward(m, d)

    def ptr(obj: Any, off: int) -> int:
        return ctypes.c_uint64.from_address(obj._address + off).value

    checks = {
        "mjData.qpos": ptr(d, D_QPOS) == d.qpos.ctypes.data,
        "mjData.qvel": ptr(d, D_QVEL) == d.qvel.ctypes.data,
        "mjData.ctrl": ptr(d, D_CTRL) == d.ctrl.ctypes.data,
        "mjData.xfrc_applied": ptr(d, D_XFRC) == d.xfrc_applied.ctypes.data,
        "mjData.userdata": ptr(d, D_USERDATA) == d.userdata.ctypes.data,
        "mjData.time": ctypes.c_double.from_address(d._address + D_TIME).value == 0.125,
        "mjData.ncon": ctypes.c_int.from_address(d._address + D_NCON).value == d.ncon > 0,
        "mjModel.nnumeric": ctypes.c_int64.from_address(m._address + M_NNUMERIC).value == 2,
        "mjModel.nuserdata": ctypes.c_int64.from_address(m._address + M_NUSERDATA).value == 3,
        "mjModel.numeric_adr": ptr(m, M_NUMERIC_ADR) == m.numeric_adr.ctypes.data,
        "mjModel.numeric_data": ptr(m, M_NUMERIC_DATA) == m.numeric_data.ctypes.data,
    }
    bad = [k for k, ok in checks.items() if not ok]
    if bad:
        raise ImportError(
            f"drone_nav: struct offsets derived from mujoco.introspect do not match MuJoCo "
            f"{mujoco.__version__} for {bad}; the native controller cannot run on this build")


_check_offsets()


# ---- raw memory access inside numba ----------------------------------------------------------------
def _byte_ptr(builder: ir.IRBuilder, base: ir.Value, off: ir.Value) -> ir.Value:
    return builder.gep(builder.bitcast(base, ir.IntType(8).as_pointer()), [off])


def _pointer_loader(nb_type: types.Type, ir_type: ir.Type, doc: str) -> Any:
    """An intrinsic ``f(base, off) -> *(T**)(base + off)``: the pointer stored in a struct field."""

    @intrinsic
    def load(typingctx, base, off):
        sig = types.CPointer(nb_type)(types.voidptr, types.intp)

        def codegen(context, builder, signature, args):
            p = _byte_ptr(builder, args[0], args[1])
            return builder.load(builder.bitcast(p, ir_type.as_pointer().as_pointer()))

        return sig, codegen

    load.__doc__ = doc
    return load


def _field_address(nb_type: types.Type, ir_type: ir.Type, doc: str) -> Any:
    """An intrinsic ``f(base, off) -> (T*)(base + off)``: the address of a value stored in a struct."""

    @intrinsic
    def address(typingctx, base, off):
        sig = types.CPointer(nb_type)(types.voidptr, types.intp)

        def codegen(context, builder, signature, args):
            return builder.bitcast(_byte_ptr(builder, args[0], args[1]), ir_type.as_pointer())

        return sig, codegen

    address.__doc__ = doc
    return address


_deref_f64p = _pointer_loader(types.float64, ir.DoubleType(), "*(double**)(base + off)")
_deref_i32p = _pointer_loader(types.int32, ir.IntType(32), "*(int**)(base + off)")
_field_f64 = _field_address(types.float64, ir.DoubleType(), "(double*)(base + off)")
_field_i64 = _field_address(types.int64, ir.IntType(64), "(int64*)(base + off)")
_field_i32 = _field_address(types.int32, ir.IntType(32), "(int*)(base + off)")


def _cache_dir() -> str:
    """Numba cache directory keyed by a hash of every source the callback compiles in.

    Numba's own cache only watches the file of the decorated function, not the controller modules it
    inlines, so an edit to ``cascade.py`` would otherwise run stale machine code.
    """
    import hashlib
    import os
    from pathlib import Path

    here = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for name in ("native.py", "step.py", "cascade.py", "rotor.py", "layout.py"):
        h.update((here / name).read_bytes())
    h.update(f"{mujoco.__version__} {numba.__version__}".encode())
    root = Path(os.environ.get("DRONE_NAV_CACHE", Path.home() / ".cache" / "drone_nav"))
    return str(root / "numba" / h.hexdigest()[:16])


def _compile(fn: Any) -> Any:
    """``numba.cfunc`` of the dispatcher, cached on disk under :func:`_cache_dir` when writable."""
    sig = types.void(types.voidptr, types.voidptr)
    previous = numba.config.CACHE_DIR
    try:
        numba.config.CACHE_DIR = _cache_dir()
        return numba.cfunc(sig, nopython=True, cache=True)(fn)
    except OSError:  # unwritable cache location: compile in memory
        return numba.cfunc(sig, nopython=True)(fn)
    finally:
        numba.config.CACHE_DIR = previous


def _dispatch_py(m, d):
    nnum = numba.carray(_field_i64(m, M_NNUMERIC), 1)[0]
    if nnum < 2:
        return
    nud = numba.carray(_field_i64(m, M_NUSERDATA), 1)[0]
    if nud < L.STATE_SIZE:
        return
    adr = numba.carray(_deref_i32p(m, M_NUMERIC_ADR), 2)
    data = _deref_f64p(m, M_NUMERIC_DATA)
    rp = numba.carray(data, adr[0] + L.ROTOR_SIZE)[adr[0]:]
    cp = numba.carray(data, adr[1] + L.CTRL_SIZE)[adr[1]:]
    if rp[L.R_MAGIC] != L.MAGIC or cp[L.C_MAGIC] != L.MAGIC:
        return
    qa = int(rp[L.R_QPOS])
    va = int(rp[L.R_QVEL])
    ca = int(rp[L.R_CTRL])
    body = int(rp[L.R_BODY])
    qpos = numba.carray(_deref_f64p(d, D_QPOS), qa + 7)
    qvel = numba.carray(_deref_f64p(d, D_QVEL), va + 6)
    ctrl = numba.carray(_deref_f64p(d, D_CTRL), ca + 4)
    xfrc = numba.carray(_deref_f64p(d, D_XFRC), 6 * body + 6)
    s = numba.carray(_deref_f64p(d, D_USERDATA), L.STATE_SIZE)
    t = numba.carray(_field_f64(d, D_TIME), 1)[0]
    ncon = numba.carray(_field_i32(d, D_NCON), 1)[0]
    physics_step(rp, cp, s, t, qpos[qa:qa + 3], qpos[qa + 3:qa + 7], qvel[va:va + 3], qvel[va + 3:va + 6],
                 ncon, ctrl[ca:ca + 4], xfrc[6 * body:6 * body + 6])


_dispatch = _compile(_dispatch_py)
DISPATCHER_ADDRESS: int = _dispatch.address
"""Address of the compiled ``void(const mjModel*, mjData*)`` callback."""


def install() -> None:
    """Make the native dispatcher MuJoCo's process-global control callback (idempotent)."""
    mujoco.set_mjcb_control(_dispatch.ctypes)


def installed() -> bool:
    """Whether the native dispatcher is the current control callback."""
    cb = mujoco.get_mjcb_control()
    if cb is None:
        return False
    try:
        return ctypes.cast(cb, ctypes.c_void_p).value == DISPATCHER_ADDRESS
    except (TypeError, ctypes.ArgumentError):
        return False

