"""One hand-vectorised step of the compiled accumulate kernel (imported by ``_numba`` only).

Numba's LLVM turns no table lookup by a computed index into vector code, and this CPU's
gathers are no faster than scalar loads. A transfer function has few intervals, though: with
at most 16, every per-interval parameter fits in one 16-lane register, and AVX-512's
``vpermps`` looks up 16 samples' intervals in one instruction. :func:`table_block` does the
table step of :func:`raycast_core._numba._accumulate` for a block of 16 samples that way,
with the same float32 and float64 operations in the same order as the scalar loop (no fused
multiply-adds), so the results are bit for bit the same (``tests/test_speed_paths.py``).

Without AVX-512 the same function is emitted with per-lane element extraction (portable and
slow); the kernel then keeps its scalar loop (:func:`vector_table_ok` is False).
"""

import llvmlite.binding as _llvm
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

__all__ = ["TABLE_LANES", "table_block", "vector_table_ok"]

#: samples per call, and the most table intervals it takes
TABLE_LANES = 16
#: per interval: key, weight scale, alpha base, alpha delta, then base and delta of r, g, b
TABLE_PARAMETERS = 10

_W = TABLE_LANES
_F32, _F64, _I32, _I64 = ir.FloatType(), ir.DoubleType(), ir.IntType(32), ir.IntType(64)


def vector_table_ok():
    """True when this CPU has AVX-512 (``vpermps`` on 16 lanes)."""
    return bool(_llvm.get_host_cpu_features().get("avx512f", False))


def _vec(t):
    return ir.VectorType(t, _W)


def _pointer(context, builder, arrty, arr, t):
    data = context.make_array(arrty)(context, builder, arr).data
    return builder.bitcast(data, _vec(t).as_pointer())


def _splat(builder, value, t):
    v = builder.insert_element(ir.Constant(_vec(t), None), value, ir.Constant(_I32, 0))
    return builder.shuffle_vector(v, ir.Constant(_vec(t), None),
                                  ir.Constant(_vec(_I32), [0] * _W))


def _lookup(builder, table, index):
    """``table[index]`` per lane: vpermps with AVX-512, else lane by lane."""
    if vector_table_ok():
        fnty = ir.FunctionType(_vec(_F32), [_vec(_F32), _vec(_I32)])
        name = "llvm.x86.avx512.permvar.sf.512"
        fn = builder.module.globals.get(name) or ir.Function(builder.module, fnty, name=name)
        return builder.call(fn, [table, index])
    out = ir.Constant(_vec(_F32), None)
    for lane in range(_W):
        i = builder.extract_element(index, ir.Constant(_I32, lane))
        i = builder.and_(i, ir.Constant(_I32, _W - 1))
        out = builder.insert_element(out, builder.extract_element(table, i),
                                     ir.Constant(_I32, lane))
    return out


@intrinsic
def table_block(typingctx, dens, los, vtab, Mf, Mm1, M1, alpha, cr, cg, cb, t0, gf):
    """For lanes j < 16: the weight w of ``dens[j]`` in its interval ``los[j]``, the table's
    alpha and colours at w, and the opacity table position: row ``t0[j]`` (interval times
    M + 1 plus grid step) and fraction ``gf[j]``, exactly as ``_accumulate``'s scalar loop.

    ``vtab`` (10 * 16 float32): parameter p of interval q at ``p * 16 + q``. ``dens``,
    ``los`` (int64) and the outputs hold 16 lanes each; lanes past a block's end hold earlier
    (finite, in range) values and give results nobody reads.
    """
    sig = types.void(dens, los, vtab, Mf, Mm1, M1, alpha, cr, cg, cb, t0, gf)

    def codegen(context, builder, sig, args):
        A = sig.args
        dens_, los_, vtab_, Mf_, Mm1_, M1_ = args[:6]
        d = builder.load(_pointer(context, builder, A[0], dens_, _F32), align=4)
        lo = builder.trunc(builder.load(_pointer(context, builder, A[1], los_, _I64), align=8),
                           _vec(_I32))
        rows = _pointer(context, builder, A[2], vtab_, _F32)
        P = [_lookup(builder, builder.load(builder.gep(rows, [ir.Constant(_I32, p)]), align=4),
                     lo) for p in range(TABLE_PARAMETERS)]
        zero = ir.Constant(_vec(_F32), [0.0] * _W)
        one = ir.Constant(_vec(_F32), [1.0] * _W)
        # w = min(max((d - key) * scale, 0), 1), as Numba's max and min select
        w = builder.fmul(builder.fsub(d, P[0]), P[1])
        w = builder.select(builder.fcmp_ordered(">", w, zero), w, zero)
        w = builder.select(builder.fcmp_ordered("<", w, one), w, one)
        outputs = [builder.fadd(builder.fmul(P[3], w), P[2])]            # alpha
        for c in range(3):                                                # r, g, b
            outputs.append(builder.fadd(builder.fmul(P[5 + 2 * c], w), P[4 + 2 * c]))
        for k, value in enumerate(outputs):
            builder.store(value, _pointer(context, builder, A[6 + k], args[6 + k], _F32),
                          align=4)
        # the opacity table's grid step (below M) and the fraction past it
        g = builder.fmul(w, _splat(builder, Mf_, _F32))
        gi = builder.fptoui(g, _vec(_I32))
        top = _splat(builder, builder.trunc(Mm1_, _I32), _I32)
        gi = builder.select(builder.icmp_unsigned("<", gi, top), gi, top)
        frac = builder.fpext(builder.fsub(g, builder.uitofp(gi, _vec(_F32))), _vec(_F64))
        row = builder.add(builder.mul(lo, _splat(builder, builder.trunc(M1_, _I32), _I32)), gi)
        builder.store(builder.zext(row, _vec(_I64)),
                      _pointer(context, builder, A[10], args[10], _I64), align=8)
        builder.store(frac, _pointer(context, builder, A[11], args[11], _F64), align=8)
        return context.get_dummy_value()

    return sig, codegen
