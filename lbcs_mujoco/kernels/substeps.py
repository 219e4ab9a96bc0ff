"""A control period's physics steps in one compiled call: `mj_step` called from the kernel
through its C address, MuJoCo's contacts scanned in memory after each step (docs/
performance.md, "The MuJoCo control period").

    steps, hit = step_until_collision(layout, collides, substeps, mocap_pos, rows, boid_pos,
                                      boid_z)
    steps, outcome = steps_then_read(layout, collides, substeps, mocap_pos, rows, boid_pos,
                                     boid_z, qpos, qvel, adr, geometry, theta, state, slip,
                                     max_slip, max_residual, previous, sigma, dt, error_sq,
                                     command_sq)

`layout` (int64, LAYOUT entries) holds addresses and offsets that `physics/mujoco_memory.py` reads
from the loaded MuJoCo library and checks against the Python bindings' own views: the C
function `mj_step`, the mjModel and mjData, the offsets in mjData of `ncon` and of the
`contact` pointer, and the size of an mjContact and the offset of its `geom` pair. This
module never imports mujoco: it sees numbers only.

The kernel does what the Python loop does (`mj_step`, then `ContactLog.update`) for the
common case, a period in which no contact joins two colliding geoms (neither is the ground:
`collides`): it stops right after the first step that has such a contact, so that the
contact log folds that step in and the period goes on in Python; the physics is the same
sequence of `mj_step` calls either way. Before the first step it writes the boids' positions
into MuJoCo's `mocap_pos` (rows `rows`, height `boid_z`), as `MujocoPhysics._write_boids`.

`steps_then_read` is that call followed, when the period ran to its end without such a
contact, by the readout of the cars' state (glue.read_cars, the acceleration tracker's sums
included) in the same call: a period without a collision is then one call from Python.
"""

from __future__ import annotations

from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from .glue import READ_CARS_SIGNATURE, read_cars
from .jit import JIT

# Entries of `layout`.
MJ_STEP, MODEL, DATA, NCON_AT, CONTACT_AT, CONTACT_SIZE, GEOM_AT = range(7)
LAYOUT = 7
# Held: MuJoCo's warning and error handlers of the Python bindings may call back into Python.
WITH_GIL = {**JIT, "nogil": False}


@intrinsic
def _call_step(typingctx, function, model, data):
    """function(model, data) for the C address `function` of `void f(const mjModel*,
    mjData*)`; the other two are addresses too."""
    def codegen(context, builder, signature, args):
        pointer = ir.IntType(8).as_pointer()
        kind = ir.FunctionType(ir.VoidType(), [pointer, pointer])
        callee = builder.inttoptr(args[0], kind.as_pointer())
        builder.call(callee, [builder.inttoptr(args[1], pointer),
                              builder.inttoptr(args[2], pointer)])
        return context.get_dummy_value()

    return types.void(types.int64, types.int64, types.int64), codegen


@intrinsic
def _load_int32(typingctx, address):
    """The C int at `address`."""
    def codegen(context, builder, signature, args):
        return builder.load(builder.inttoptr(args[0], ir.IntType(32).as_pointer()))

    return types.int32(types.int64), codegen


@intrinsic
def _load_int64(typingctx, address):
    """The 64-bit word (a pointer) at `address`."""
    def codegen(context, builder, signature, args):
        return builder.load(builder.inttoptr(args[0], ir.IntType(64).as_pointer()))

    return types.int64(types.int64), codegen


@njit(**WITH_GIL)
def step_until_collision(layout, collides, substeps, mocap_pos, rows, boid_pos,
                         boid_z) -> tuple[int, bool]:
    """mocap_pos[rows[i]] = (boid_pos[i], boid_z), then mj_step up to `substeps` times
    (module docstring). Returns (steps taken, whether the last of them has a contact whose
    geoms g1, g2 both have `collides[g]`)."""
    for i in range(rows.shape[0]):
        mocap_pos[rows[i], 0] = boid_pos[i, 0]
        mocap_pos[rows[i], 1] = boid_pos[i, 1]
        mocap_pos[rows[i], 2] = boid_z
    function, model, data = layout[MJ_STEP], layout[MODEL], layout[DATA]
    for step in range(substeps):
        _call_step(function, model, data)
        ncon = _load_int32(data + layout[NCON_AT])
        if ncon > 0:
            first = _load_int64(data + layout[CONTACT_AT]) + layout[GEOM_AT]
            for c in range(ncon):
                geom = first + c * layout[CONTACT_SIZE]
                if collides[_load_int32(geom)] and collides[_load_int32(geom + 4)]:
                    return step + 1, True
    return substeps, False


# Outcomes of steps_then_read.
COLLIDED, READ, NOT_FINITE = 0, 1, 2


@njit(**WITH_GIL)
def steps_then_read(layout, collides, substeps, mocap_pos, rows, boid_pos, boid_z, qpos, qvel,
                    adr, geometry, theta, state, slip, max_slip, max_residual, previous, sigma,
                    dt, error_sq, command_sq) -> tuple[int, int]:
    """step_until_collision, then, when no step had a collision, read_cars with the
    acceleration tracker (module docstring). Returns (steps taken, COLLIDED: the caller
    folds the last step's contacts in and goes on, nothing read; READ: `state`, `slip` hold
    the measured cars; NOT_FINITE: qpos is not finite, nothing read)."""
    steps, hit = step_until_collision(layout, collides, substeps, mocap_pos, rows, boid_pos,
                                      boid_z)
    if hit:
        return steps, COLLIDED
    finite = read_cars(qpos, qvel, adr, geometry, theta, state, slip, max_slip, max_residual,
                       previous, sigma, dt, True, error_sq, command_sq)
    return steps, READ if finite else NOT_FINITE


_LAYOUT = types.Array(types.int64, 1, "C", readonly=True)
_STEPS = (_LAYOUT, types.Array(types.boolean, 1, "C", readonly=True), types.int64,
          types.float64[:, ::1], _LAYOUT, types.Array(types.float64, 2, "A", readonly=True),
          types.float64)
_READ = READ_CARS_SIGNATURE[:12] + READ_CARS_SIGNATURE[13:]  # all but `track` (True)
ENTRY_POINTS = (
    (step_until_collision, _STEPS),
    (steps_then_read, _STEPS + _READ),
)
