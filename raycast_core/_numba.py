"""Optional compiled kernels: the renderer's inner loop in Numba, used when it is installed.

Nothing here is required: without Numba (``pip install numba``, the ``fast`` extra)
:func:`available` is False and :func:`raycast_core.render` runs its NumPy path. The kernels
do what :func:`raycast_core.render.march` does, one ray at a time, sample by sample, with the
same float32 sample positions, trilinear arithmetic and transfer-function lookup, the same
float64 opacities (:func:`raycast_core.compositing.corrected_opacity`) and transmittance
products, and the same empty-space skipping rule. They are compiled without fused
multiply-adds (NumPy has none), so the densities, opacities and transmittance are bit for bit
the NumPy path's: every ray stops at the same sample, and the images agree to float32
rounding of the colour sums (1e-6; in practice they are equal). They release the GIL, so the
renderer's threads over chunks of rays run them in parallel. Records (``cast_ray``) always use
the NumPy path. :class:`CameraRays` makes a chunk's camera rays in the worker thread (bit for
bit those of ``Camera.pixel_rays`` and ``render._Rays``), so no single-threaded set-up runs
before the kernels.

Average and maximum have their own kernel, :func:`_reduce` (the densities in blocks, as
below, summed by length or maximised), and so has pre-integrated accumulate,
:func:`_preintegrated` (a block's segment ends at once); first uses :func:`_march`. Accumulate without pre-integration (the common case) has its own kernel,
:func:`_accumulate`:
blocks of samples per ray taken in short dependency-free loops (positions, densities, table
lookups) before one compositing loop, samples of zero alpha composited as o = 0 (no change),
jumps over empty macrocells from each block's start, each ray's span inside the occupied box
found in the kernel, and the opacity correction of full-length segments interpolated in the
table of :func:`raycast_core.compositing.opacity_table` (within 1e-9 of the exact value per
sample) as the NumPy path does. Where the CPU has AVX-512 and the table at most 16 intervals,
its table step runs 16 samples at a time in vector registers (:func:`_table_block`); in every
block kernel a sample's 8 stored corners are gathered before the lerps.

The exact maximum (``Settings.exact_maximum``) walks each ray's cells in :func:`_exact_maxima`:
the pieces, cubics and roots of :mod:`raycast_core.maxima` in the same float64 operations (so
each ray's maximum is bit for bit the NumPy walk's), with the plane crossings merged per axis
instead of sorted, and each piece skipped when its cell's 8 voxels cannot exceed the ray's best
value so far.
"""

import math
import os
import threading

import numpy as np

__all__ = ["available", "kernel_for", "unsupported"]

try:  # pragma: no cover - depends on the environment
    if os.environ.get("RAYCAST_NO_NUMBA"):
        raise ImportError("disabled by RAYCAST_NO_NUMBA")
    import numba
    from numba import njit
    _AVAILABLE = True
except ImportError:  # pragma: no cover
    numba = None
    _AVAILABLE = False


def available():
    """True when Numba can be imported (and ``RAYCAST_NO_NUMBA`` is not set)."""
    return _AVAILABLE


METHOD_IDS = {"accumulate": 0, "average": 1, "maximum": 2, "first": 3}


_U8 = np.arange(256, dtype=np.float32)   # uint8 -> float32 (the same values as a conversion)


def unsupported(volume):
    """Why the kernels cannot read ``volume``'s stored data, or "" when they can: Numba takes
    neither float16 nor non-native byte order (the NumPy path takes both, unconverted)."""
    dt = volume.data.dtype
    if not dt.isnative:
        return f"the compiled kernels need native byte order; the volume is {dt.str}"
    if dt == np.float16:
        return "the compiled kernels do not take float16 volumes"
    return ""


def kernel_for(settings):
    """A callable ``(volume, tf, rays, settings, chunk, skip, stop) -> (C, O, value)`` for one
    render (it prepares the kernels' arguments once, on its first chunk), or None when Numba
    is missing."""
    if not _AVAILABLE:
        return None
    return _Kernel()


# -- the kernels --------------------------------------------------------------------------------
if _AVAILABLE:  # pragma: no branch
    _opts = dict(nogil=True, cache=True, fastmath=False, error_model="numpy")
    _inline = dict(_opts, inline="always")

    # -- the table step in 16-lane vectors ----------------------------------------------------
    # Numba's LLVM turns no lookup by a computed index into vector code, and this CPU's
    # gathers are no faster than scalar loads. A transfer function has few intervals,
    # though: with at most 16, each per-interval parameter fits one 16-lane register, and
    # AVX-512's vpermps looks up 16 samples' intervals in one instruction. _table_block does
    # _accumulate's table step for a block of 16 samples so, with the same float32 and
    # float64 operations in the same order (no fused multiply-adds): bit for bit the scalar
    # loop (tested). Without AVX-512 it is emitted lane by lane (portable, slow) and the
    # kernel keeps its scalar loop. It lives here, not in a module of its own, because the
    # kernels' on-disk cache is invalidated by edits to this file only.
    import llvmlite.binding as _llvm
    from llvmlite import ir
    from numba import types as _types
    from numba.extending import intrinsic

    #: samples per call, and the most table intervals it takes
    _LANES = 16
    #: per interval: key, weight scale, alpha base, alpha delta, then base and delta of r, g, b
    _TABLE_PARAMETERS = 10

    _W = _LANES
    _F32, _F64, _I32, _I64 = ir.FloatType(), ir.DoubleType(), ir.IntType(32), ir.IntType(64)

    def _vector_table_ok():
        """True when this CPU has AVX-512 (``vpermps`` on 16 lanes). RAYCAST_NO_AVX512=1
        answers False, as a CPU without it does (a test compiles the portable lanes so)."""
        if os.environ.get("RAYCAST_NO_AVX512"):
            return False
        return bool(_llvm.get_host_cpu_features().get("avx512f", False))

    def _lanes(t):
        return ir.VectorType(t, _W)

    def _lanes_at(context, builder, arrty, arr, t):
        data = context.make_array(arrty)(context, builder, arr).data
        return builder.bitcast(data, _lanes(t).as_pointer())

    def _lanes_of(builder, value, t):
        v = builder.insert_element(ir.Constant(_lanes(t), None), value, ir.Constant(_I32, 0))
        return builder.shuffle_vector(v, ir.Constant(_lanes(t), None),
                                      ir.Constant(_lanes(_I32), [0] * _W))

    def _lane_lookup(builder, table, index):
        """``table[index]`` per lane: vpermps with AVX-512, else lane by lane."""
        if _vector_table_ok():
            fnty = ir.FunctionType(_lanes(_F32), [_lanes(_F32), _lanes(_I32)])
            name = "llvm.x86.avx512.permvar.sf.512"
            fn = builder.module.globals.get(name) or ir.Function(builder.module, fnty, name=name)
            return builder.call(fn, [table, index])
        out = ir.Constant(_lanes(_F32), None)
        for lane in range(_W):
            i = builder.extract_element(index, ir.Constant(_I32, lane))
            i = builder.and_(i, ir.Constant(_I32, _W - 1))
            out = builder.insert_element(out, builder.extract_element(table, i),
                                         ir.Constant(_I32, lane))
        return out

    @intrinsic
    def _table_block(typingctx, dens, los, vtab, Mf, Mm1, M1, alpha, cr, cg, cb, t0, gf):
        """For lanes j < 16: the weight w of ``dens[j]`` in its interval ``los[j]``, the table's
        alpha and colours at w, and the opacity table position: row ``t0[j]`` (interval times
        M + 1 plus grid step) and fraction ``gf[j]``, exactly as ``_accumulate``'s scalar loop.

        ``vtab`` (10 * 16 float32): parameter p of interval q at ``p * 16 + q``. ``dens``,
        ``los`` (int64) and the outputs hold 16 lanes each; lanes past a block's end hold earlier
        (finite, in range) values and give results nobody reads.
        """
        sig = _types.void(dens, los, vtab, Mf, Mm1, M1, alpha, cr, cg, cb, t0, gf)

        def codegen(context, builder, sig, args):
            A = sig.args
            dens_, los_, vtab_, Mf_, Mm1_, M1_ = args[:6]
            d = builder.load(_lanes_at(context, builder, A[0], dens_, _F32), align=4)
            lo = builder.trunc(builder.load(_lanes_at(context, builder, A[1], los_, _I64), align=8),
                               _lanes(_I32))
            rows = _lanes_at(context, builder, A[2], vtab_, _F32)
            P = [_lane_lookup(builder, builder.load(builder.gep(rows, [ir.Constant(_I32, p)]), align=4),
                         lo) for p in range(_TABLE_PARAMETERS)]
            zero = ir.Constant(_lanes(_F32), [0.0] * _W)
            one = ir.Constant(_lanes(_F32), [1.0] * _W)
            # w = min(max((d - key) * scale, 0), 1), as Numba's max and min select
            w = builder.fmul(builder.fsub(d, P[0]), P[1])
            w = builder.select(builder.fcmp_ordered(">", w, zero), w, zero)
            w = builder.select(builder.fcmp_ordered("<", w, one), w, one)
            outputs = [builder.fadd(builder.fmul(P[3], w), P[2])]            # alpha
            for c in range(3):                                                # r, g, b
                outputs.append(builder.fadd(builder.fmul(P[5 + 2 * c], w), P[4 + 2 * c]))
            for k, value in enumerate(outputs):
                builder.store(value, _lanes_at(context, builder, A[6 + k], args[6 + k], _F32),
                              align=4)
            # the opacity table's grid step (below M) and the fraction past it
            g = builder.fmul(w, _lanes_of(builder, Mf_, _F32))
            gi = builder.fptoui(g, _lanes(_I32))
            top = _lanes_of(builder, builder.trunc(Mm1_, _I32), _I32)
            gi = builder.select(builder.icmp_unsigned("<", gi, top), gi, top)
            frac = builder.fpext(builder.fsub(g, builder.uitofp(gi, _lanes(_F32))), _lanes(_F64))
            row = builder.add(builder.mul(lo, _lanes_of(builder, builder.trunc(M1_, _I32), _I32)), gi)
            builder.store(builder.zext(row, _lanes(_I64)),
                          _lanes_at(context, builder, A[10], args[10], _I64), align=8)
            builder.store(frac, _lanes_at(context, builder, A[11], args[11], _F64), align=8)
            return context.get_dummy_value()

        return sig, codegen

    # the accumulate kernel's table step in 16-lane vectors where the CPU has AVX-512
    # (RAYCAST_NO_SIMD=1: the scalar loop; the tests compare the two)
    _VEC_TABLE = _vector_table_ok() and not os.environ.get("RAYCAST_NO_SIMD")


    @njit(**_inline)
    def _density(flat, sx, sy, sz, nx, ny, nz, low, span, scale_low, scale_span, ux, uy, uz):
        # = sampling._Sampler.at, in the same float32 order
        half = np.float32(0.5)
        zero = np.float32(0.0)
        px = ux - half
        py = uy - half
        pz = uz - half
        px = max(px, zero)
        py = max(py, zero)
        pz = max(pz, zero)
        px = min(px, np.float32(nx - 1))
        py = min(py, np.float32(ny - 1))
        pz = min(pz, np.float32(nz - 1))
        ix = int(px)
        iy = int(py)
        iz = int(pz)
        if nx > 1:
            ix = min(ix, nx - 2)
            dx = sx
        else:
            dx = 0
        if ny > 1:
            iy = min(iy, ny - 2)
            dy = sy
        else:
            dy = 0
        if nz > 1:
            iz = min(iz, nz - 2)
            dz = sz
        else:
            dz = 0
        fx = px - np.float32(ix)
        fy = py - np.float32(iy)
        fz = pz - np.float32(iz)
        base = ix * sx + iy * sy + iz * sz
        a = np.float32(flat[base])
        b = np.float32(flat[base + dx])
        c00 = (b - a) * fx + a
        i = base + dy
        a = np.float32(flat[i])
        b = np.float32(flat[i + dx])
        c10 = (b - a) * fx + a
        i = base + dz
        a = np.float32(flat[i])
        b = np.float32(flat[i + dx])
        c01 = (b - a) * fx + a
        i = base + dy + dz
        a = np.float32(flat[i])
        b = np.float32(flat[i + dx])
        c11 = (b - a) * fx + a
        c00 = c00 + (c10 - c00) * fy
        c01 = c01 + (c11 - c01) * fy
        c00 = c00 + (c01 - c00) * fz
        if scale_low:
            c00 = c00 - low
        if scale_span:
            c00 = c00 / span
        c00 = max(c00, zero)
        c00 = min(c00, np.float32(1.0))
        return c00

    @njit(**_inline)
    def _tf(keys, wsc, base, delta, d, out):
        # = TransferFunction.channels: the interval, then base + w * delta; returns (lo, w)
        K = keys.shape[0]
        lo = 0
        for q in range(1, K):
            if d >= keys[q]:
                lo += 1
        w = (d - keys[lo]) * wsc[lo]
        w = max(w, np.float32(0.0))
        w = min(w, np.float32(1.0))
        for c in range(4):
            out[c] = delta[lo, c] * w + base[lo, c]
        return lo, w

    @njit(**_inline)
    def _corrected(alpha, lo, w, seg, sd, ref, ot, M, use_table):
        # = compositing.corrected_opacity for one sample (float64): the opacity table's
        # linear interpolation for full-length segments, else the formula in float64
        if use_table and alpha < np.float32(1.0) and seg == sd:
            g = w * np.float32(M)
            gi = min(np.uint64(g), np.uint64(M - 1))
            gf = np.float64(g - np.float32(gi))
            t0 = np.uint64(lo) * np.uint64(M + 1) + gi
            o0 = ot[t0]
            return o0 + (ot[t0 + np.uint64(1)] - o0) * gf
        if alpha >= np.float32(1.0):
            return 1.0
        return -math.expm1(math.log1p(-np.float64(alpha)) * np.float64(seg / ref))

    @njit(**_inline)
    def _rgba64_in(keys64, cols64, d, i, out):
        # = preintegration._rgba64_in for one density on the line of interval i
        K = keys64.shape[0]
        j = min(i + 1, K - 1)
        dk = keys64[j] - keys64[i]
        w = 0.0
        if dk > 1e-30:
            w = (d - keys64[i]) / dk
        w = min(max(w, 0.0), 1.0)
        for c in range(4):
            out[c] = cols64[i, c] + w * (cols64[j, c] - cols64[i, c])

    @njit(**_inline)
    def _mean_depth(a0, a1):
        # = preintegration._mean_depth
        if abs(a1 - a0) < 1e-6:
            m = (a0 + a1) / 2.0
            return np.inf if m >= 1.0 else -math.log1p(-m)
        F0 = ((1.0 - a0) * math.log1p(-a0) if a0 < 1.0 else 0.0) + a0
        F1 = ((1.0 - a1) * math.log1p(-a1) if a1 < 1.0 else 0.0) + a1
        return (F1 - F0) / (a1 - a0)

    @njit(**_inline)
    def _grid_coordinate(d, breaks, starts, scales, n1):
        # = PreintegrationTable.coordinates for one density
        i = 0
        for q in range(1, breaks.shape[0] - 1):
            if d >= breaks[q]:
                i += 1
        p = (d - breaks[i]) * scales[i] + starts[i]
        return min(max(p, np.float32(0.0)), n1)

    @njit(**_opts)
    def _segment_direct(keys64, cols64, front, back, length, ref, substeps, E):
        # = preintegration.segment_integrals for one segment (cut as preintegration._cuts);
        # returns tau
        c0 = np.empty(4)
        c1 = np.empty(4)
        gauss_u = (0.5 - 0.5 * math.sqrt(0.6), 0.5, 0.5 + 0.5 * math.sqrt(0.6))
        gauss_w = (5.0 / 18.0, 8.0 / 18.0, 5.0 / 18.0)
        K = keys64.shape[0]
        cuts = np.empty(substeps + 1 + K)
        for m in range(substeps + 1):
            cuts[m] = m / substeps
        span = back - front
        for q in range(K):
            c = (keys64[q] - front) / span if span != 0.0 else np.nan
            cuts[substeps + 1 + q] = min(max(c, 0.0), 1.0) if np.isfinite(c) else 0.0
        cuts.sort()
        before = 0.0
        E[0] = 0.0
        E[1] = 0.0
        E[2] = 0.0
        scale = length / ref
        for m in range(cuts.shape[0] - 1):
            dx = cuts[m + 1] - cuts[m]
            if dx == 0.0:
                continue
            mid = min(max(front + span * ((cuts[m + 1] + cuts[m]) / 2.0), 0.0), 1.0)
            i = -1
            for q in range(K):
                if keys64[q] <= mid:
                    i = q
            i = max(i, 0)
            _rgba64_in(keys64, cols64, min(max(front + span * cuts[m], 0.0), 1.0), i, c0)
            _rgba64_in(keys64, cols64, min(max(front + span * cuts[m + 1], 0.0), 1.0), i, c1)
            if c0[3] <= 0.0 and c1[3] <= 0.0:
                continue        # clear all along (alpha is linear): adds nothing to E or tau
            # = preintegration._piece_weights
            a0 = min(c0[3], 1.0)
            a1 = min(c1[3], 1.0)
            k = dx * scale
            t = _mean_depth(a0, a1) * k
            mean = 0.0
            for g in range(3):
                u = gauss_u[g]
                mean += gauss_w[g] * math.exp(-((u * k) * _mean_depth(a0, a0 + u * (a1 - a0))))
            slope = mean - math.exp(-t)
            o = -math.expm1(-t)
            T = math.exp(-before)
            for c in range(3):
                E[c] += T * (c0[c] * o + (c1[c] - c0[c]) * slope)
            before += t
        return before

    @njit(**_inline)
    def _lookup(d_front, d, ptable, psize, pbreaks, pstarts, pscales, vals):
        # = PreintegrationTable.lookup for one segment: (E r, g, b, tau), bilinear
        n1 = np.float32(psize - 1)
        pf = _grid_coordinate(d_front, pbreaks, pstarts, pscales, n1)
        pb = _grid_coordinate(d, pbreaks, pstarts, pscales, n1)
        i0 = min(int(pf), psize - 2)
        j0 = min(int(pb), psize - 2)
        wf = pf - np.float32(i0)
        wb = pb - np.float32(j0)
        b00 = i0 * psize + j0
        for c in range(4):
            v00 = ptable[b00, c]
            v01 = ptable[b00 + 1, c]
            v10 = ptable[b00 + psize, c]
            v11 = ptable[b00 + psize + 1, c]
            v0 = v00 + wb * (v01 - v00)
            v1 = v10 + wb * (v11 - v10)
            vals[c] = v0 + wf * (v1 - v0)
        return vals[0], vals[1], vals[2], max(np.float64(vals[3]), 0.0)

    @njit(**_inline)
    def _position(k, off, sd, n, length):
        # = render._Rays.positions
        if k == n - 1:
            last_start = (n - 1) * np.float64(sd)
            return np.float32(last_start + np.float64(off) * (length - last_start))
        s = np.float32(k)
        s = s + off
        return s * sd

    @njit(**_inline)
    def _jump(dist, mshape0, mshape1, mshape2, msize, ex, ey, ez, qx, qy, qz, s, px, py, pz,
              sd, off, k):
        # = render.EmptySpace.advance for one ray: the next sample index that may matter
        inv = np.float32(1.0 / msize)
        cx = int(px * inv) if px > 0 else -1
        cy = int(py * inv) if py > 0 else -1
        cz = int(pz * inv) if pz > 0 else -1
        cx = min(max(cx, 0), mshape0 - 1)
        cy = min(max(cy, 0), mshape1 - 1)
        cz = min(max(cz, 0), mshape2 - 1)
        D = dist[(cx * mshape1 + cy) * mshape2 + cz]
        if D <= 0:
            return k
        margin = 1e-3
        best = np.inf
        cs = (cx, cy, cz)
        ps = (np.float64(px), np.float64(py), np.float64(pz))
        ds = (np.float64(qx), np.float64(qy), np.float64(qz))
        for a in range(3):
            lo = (cs[a] - D + 1.0) * msize + margin
            hi = (cs[a] + D) * msize - margin
            if ds[a] > 0:
                t = (hi - ps[a]) / ds[a]
            elif ds[a] < 0:
                t = (lo - ps[a]) / ds[a]
            else:
                t = np.inf
            best = min(best, t)
        t_exit = np.float64(s) + max(best, 0.0)
        kn = math.ceil(t_exit / np.float64(sd) - np.float64(off))
        if kn > 4e18:
            kn = 4e18
        kn = np.int64(kn)
        return max(kn, k)

    @njit(**_opts)
    def _march(flat, sx, sy, sz, nx, ny, nz, low, span, scale_low, scale_span, lut,
               keys, wsc, base, delta, entry, step, n_all, length_all, offset_all,
               rows, k_first, k_last, method, sd, cutoff_tol, Y, correction, ref,
               use_skip, dist, mshape0, mshape1, mshape2, msize,
               preint, ptable, psize, pbreaks, pstarts, pscales, plength, keys64, cols64,
               substeps, ref64, otable,
               C_out, O_out, value_out):
        ot = otable.ravel()
        M = otable.shape[1] - 1
        use_table = M > 0
        rgba = np.empty(4, np.float32)
        vals = np.empty(4, np.float32)
        E = np.empty(3)
        for i in range(rows.shape[0]):
            n, L, off, ex, ey, ez, qx, qy, qz, _, _ = _ray(
                rows[i], entry, step, n_all, length_all, offset_all, sd)
            k = k_first[i]
            stop = k_last[i]
            T = 1.0
            Cr = 0.0
            Cg = 0.0
            Cb = 0.0
            total = 0.0
            covered = 0.0
            peak = np.float32(0.0)
            found = False
            have_front = False
            d_front = np.float32(0.0)
            while k < stop:
                if preint:
                    # segment k runs from s_(k-1) (the entry point for k = 0) to s_k
                    if k == 0:
                        sf = np.float32(0.0)
                    else:
                        sf = _position(k - 1, off, sd, n, L)
                    if use_skip:
                        fx_ = ex + sf * qx
                        fy_ = ey + sf * qy
                        fz_ = ez + sf * qz
                        kn = _jump(dist, mshape0, mshape1, mshape2, msize, ex, ey, ez,
                                   qx, qy, qz, sf, fx_, fy_, fz_, sd, off, k)
                        if kn > k:
                            k = kn
                            have_front = False
                            continue
                    if not have_front:
                        d_front = _density(flat, sx, sy, sz, nx, ny, nz, low, span, scale_low,
                                           scale_span, ex + sf * qx, ey + sf * qy, ez + sf * qz)
                    s = _position(k, off, sd, n, L)
                    d = _density(flat, sx, sy, sz, nx, ny, nz, low, span, scale_low,
                                 scale_span, ex + s * qx, ey + s * qy, ez + s * qz)
                    if k == n - 1:
                        seg = np.float32(L - (n - 1) * np.float64(sd))
                    else:
                        seg = sd
                    if seg != plength:     # (= PreintegrationTable.segments)
                        tau = min(_segment_direct(keys64, cols64, np.float64(d_front),
                                                  np.float64(d), np.float64(seg), ref64,
                                                  substeps, E), 80.0)
                        e0, e1, e2 = E[0], E[1], E[2]
                    else:
                        e0, e1, e2, tau = _lookup(d_front, d, ptable, psize, pbreaks,
                                                  pstarts, pscales, vals)
                    a = -math.expm1(-tau)
                    Cr += T * e0
                    Cg += T * e1
                    Cb += T * e2
                    T = T * (1.0 - a)
                    d_front = d
                    have_front = True
                    if 1.0 - T >= cutoff_tol:
                        break
                    k += 1
                    continue
                s = _position(k, off, sd, n, L)
                px = ex + s * qx
                py = ey + s * qy
                pz = ez + s * qz
                if use_skip:
                    kn = _jump(dist, mshape0, mshape1, mshape2, msize, ex, ey, ez, qx, qy, qz,
                               s, px, py, pz, sd, off, k)
                    if kn > k:
                        k = kn
                        continue
                d = _density(flat, sx, sy, sz, nx, ny, nz, low, span, scale_low, scale_span,
                             px, py, pz)
                if method == 0:
                    lo, wt = _tf(keys, wsc, base, delta, d, rgba)
                    alpha = rgba[3]
                    if correction:
                        if k == n - 1:
                            seg = np.float32(L - (n - 1) * np.float64(sd))
                        else:
                            seg = sd
                        a = _corrected(alpha, lo, wt, seg, sd, ref, ot, M, use_table)
                        a = a if alpha != np.float32(0.0) else 0.0
                    else:
                        a = np.float64(alpha)
                    w = T * np.float64(a)
                    Cr += w * rgba[0]
                    Cg += w * rgba[1]
                    Cb += w * rgba[2]
                    T = T * (1.0 - np.float64(a))
                    if 1.0 - T >= cutoff_tol:
                        break
                elif method == 1:
                    if k == n - 1:
                        seg64 = L - (n - 1) * np.float64(sd)
                        seg = np.float32(seg64)
                    else:
                        seg = sd
                    total += np.float64(seg) * np.float64(d)
                    covered += np.float64(seg)
                elif method == 2:
                    peak = max(peak, d)
                else:
                    if d >= Y:
                        found = True
                        break
                k += 1
            if method == 0:
                C_out[i, 0] = Cr
                C_out[i, 1] = Cg
                C_out[i, 2] = Cb
                O_out[i] = 1.0 - T
            elif method == 1:
                value_out[i] = np.float32(total / covered) if covered > 0 else np.float32(0.0)
            elif method == 2:
                value_out[i] = peak
            else:
                value_out[i] = np.float32(1.0) if found else np.float32(0.0)

    # -- the fused accumulate kernel ------------------------------------------------------------
    _BLOCK = 16
    @njit(**_inline)
    def _box_span(ex, ey, ez, qx, qy, qz, lo, hi, sd, n):
        # = render._occupied_span for one ray: the sample indices [k, stop) inside the box
        # (lo, hi) around all occupied macrocells, by sampling.intersect_box's slab test
        t_lo = -np.inf
        t_hi = np.inf
        es = (np.float64(ex), np.float64(ey), np.float64(ez))
        qs = (np.float64(qx), np.float64(qy), np.float64(qz))
        for a in range(3):
            o = es[a]
            d = qs[a]
            if d == 0.0:
                if o >= lo[a] and o <= hi[a]:
                    tmin = -np.inf
                    tmax = np.inf
                else:
                    tmin = np.inf
                    tmax = -np.inf
            else:
                t1 = (lo[a] - o) / d
                t2 = (hi[a] - o) / d
                tmin = min(t1, t2)
                tmax = max(t1, t2)
            t_lo = max(t_lo, tmin)
            t_hi = min(t_hi, tmax)
        t_in = max(t_lo, 0.0)
        if not t_hi > t_in:
            return n, 0
        d64 = np.float64(sd)
        k = max(np.int64(math.floor(t_in / d64) - 1), 0)
        stop = min(n, np.int64(math.ceil(t_hi / d64) + 1))
        return k, stop

    @njit(**_inline)
    def _ray(r, entry, step, n_all, length_all, offset_all, sd):
        # one ray of render._Rays: samples, chord, offset, entry point, step, and the
        # position and length of its last sample (_Rays.positions, last_length)
        n = n_all[r]
        L = length_all[r]
        off = offset_all[r]
        last_start = (n - 1) * np.float64(sd)
        s_last = np.float32(last_start + np.float64(off) * (L - last_start))
        return (n, L, off, entry[r, 0], entry[r, 1], entry[r, 2], step[r, 0], step[r, 1],
                step[r, 2], s_last, np.float32(L - last_start))

    @njit(**_inline)
    def _block_buffers(B):
        # dens, fxs, fys, fzs, bs of _block_densities
        # zeroed: the vector table step (_table_block) reads all lanes, also past a short block
        return (np.zeros(B, np.float32), np.empty(B, np.float32), np.empty(B, np.float32),
                np.empty(B, np.float32), np.empty(B, np.uint64))

    @njit(**_inline)
    def _geometry(nx, ny, nz, sx, sy, sz):
        # the volume's constants for _block_densities: the largest point and cell index per
        # axis, element strides, and the unsigned offsets of the 7 other corners (the strides
        # are non-negative, see _arguments: unsigned indices need no wraparound code)
        dx = np.uint64(sx if nx > 1 else 0)
        dy = np.uint64(sy if ny > 1 else 0)
        dz = np.uint64(sz if nz > 1 else 0)
        return (np.float32(nx - 1), np.float32(ny - 1), np.float32(nz - 1),
                max(nx - 2, 0), max(ny - 2, 0), max(nz - 2, 0), sx, sy, sz,
                dx, dy, dz, dx + dy, dx + dz, dy + dz, dx + dy + dz)

    @njit(**_inline)
    def _block_densities(flat, lut, geo, k, nb, n, off, sd, s_last, ex, ey, ez, qx, qy, qz, low,
                         span, fxs, fys, fzs, bs, dens, cv):
        # densities of samples k .. k + nb - 1 of one ray into dens[:nb], as
        # sampling._Sampler.at: loops without carried dependencies (positions, cells and
        # fractions; the 8 stored corners into cv (8, nb); the trilinear lerps), so the
        # samples of a block overlap in the core instead of waiting on one chain per sample
        xmax, ymax, zmax, ixmax, iymax, izmax, sx, sy, sz, dx, dy, dz, dxy, dxz, dyz, dxyz = geo
        half = np.float32(0.5)
        zero = np.float32(0.0)
        one = np.float32(1.0)
        for j in range(nb):
            kk = k + j
            s = (np.float32(kk) + off) * sd
            s = s_last if kk == n - 1 else s
            px = min(max(ex + s * qx - half, zero), xmax)
            py = min(max(ey + s * qy - half, zero), ymax)
            pz = min(max(ez + s * qz - half, zero), zmax)
            ix = min(np.int64(px), ixmax)
            iy = min(np.int64(py), iymax)
            iz = min(np.int64(pz), izmax)
            fxs[j] = px - np.float32(ix)
            fys[j] = py - np.float32(iy)
            fzs[j] = pz - np.float32(iz)
            bs[j] = np.uint64(ix * sx + iy * sy + iz * sz)
        if cv is not None:
            # the 8 stored corners of each sample first (into cv), then the lerps: 20-25%
            # faster in every kernel than loading the corners in the lerp loop (cv None,
            # which no kernel passes now). Measured, not understood: without that branch
            # below (it is kept at run time) LLVM compiles the lerp loop differently and
            # the kernels are 20% slower again
            for j in range(nb):
                b0 = bs[j]
                cv[0, j] = flat[b0]
                cv[1, j] = flat[b0 + dx]
                cv[2, j] = flat[b0 + dy]
                cv[3, j] = flat[b0 + dxy]
                cv[4, j] = flat[b0 + dz]
                cv[5, j] = flat[b0 + dxz]
                cv[6, j] = flat[b0 + dyz]
                cv[7, j] = flat[b0 + dxyz]
        for j in range(nb):
            fx = fxs[j]
            fy = fys[j]
            fz = fzs[j]
            if cv is not None:
                v000 = np.float32(cv[0, j])
                v100 = np.float32(cv[1, j])
                v010 = np.float32(cv[2, j])
                v110 = np.float32(cv[3, j])
                v001 = np.float32(cv[4, j])
                v101 = np.float32(cv[5, j])
                v011 = np.float32(cv[6, j])
                v111 = np.float32(cv[7, j])
            elif lut is not None:
                # uint8: a table load instead of an int-to-float conversion (the same value)
                b0 = bs[j]
                v000 = lut[flat[b0]]
                v100 = lut[flat[b0 + dx]]
                v010 = lut[flat[b0 + dy]]
                v110 = lut[flat[b0 + dxy]]
                v001 = lut[flat[b0 + dz]]
                v101 = lut[flat[b0 + dxz]]
                v011 = lut[flat[b0 + dyz]]
                v111 = lut[flat[b0 + dxyz]]
            else:
                b0 = bs[j]
                v000 = np.float32(flat[b0])
                v100 = np.float32(flat[b0 + dx])
                v010 = np.float32(flat[b0 + dy])
                v110 = np.float32(flat[b0 + dxy])
                v001 = np.float32(flat[b0 + dz])
                v101 = np.float32(flat[b0 + dxz])
                v011 = np.float32(flat[b0 + dyz])
                v111 = np.float32(flat[b0 + dxyz])
            c00 = (v100 - v000) * fx + v000
            c10 = (v110 - v010) * fx + v010
            c01 = (v101 - v001) * fx + v001
            c11 = (v111 - v011) * fx + v011
            c00 = c00 + (c10 - c00) * fy
            c01 = c01 + (c11 - c01) * fy
            d = c00 + (c01 - c00) * fz
            # always scaled: x - 0 and x / 1 are exact, and no branch in the loop
            d = (d - low) / span
            dens[j] = min(max(d, zero), one)

    @njit(nogil=True, cache=True, fastmath=False, error_model="numpy", boundscheck=False)
    def _reduce(flat, sx, sy, sz, nx, ny, nz, low, span, scale_low, scale_span, lut, entry,
                step,
                n_all, length_all, offset_all, rows, k_first, k_last, sd, method, value_out):
        # average (method 1) and maximum (2): the densities of _march in blocks
        # (_block_densities), summed by the length each stands for, or their maximum
        B = _BLOCK
        geo = _geometry(nx, ny, nz, sx, sy, sz)
        dens, fxs, fys, fzs, bs = _block_buffers(B)
        cv = np.empty((8, B), flat.dtype)
        for i in range(rows.shape[0]):
            n, L, off, ex, ey, ez, qx, qy, qz, s_last, seg_last = _ray(
                rows[i], entry, step, n_all, length_all, offset_all, sd)
            k = k_first[i]
            stop = k_last[i]
            total = 0.0
            covered = 0.0
            peak = np.float32(0.0)
            while k < stop:
                nb = min(B, stop - k)
                _block_densities(flat, lut, geo, k, nb, n, off, sd, s_last, ex, ey, ez, qx, qy, qz,
                                 low, span, fxs, fys, fzs, bs, dens, cv)
                if method == 1:
                    for j in range(nb):
                        seg = seg_last if k + j == n - 1 else sd
                        total += np.float64(seg) * np.float64(dens[j])
                        covered += np.float64(seg)
                else:
                    for j in range(nb):
                        peak = max(peak, dens[j])
                k += nb
            if method == 1:
                value_out[i] = np.float32(total / covered) if covered > 0 else np.float32(0.0)
            else:
                value_out[i] = peak

    @njit(nogil=True, cache=True, fastmath=False, error_model="numpy", boundscheck=False)
    def _preintegrated(flat, sx, sy, sz, nx, ny, nz, low, span, scale_low, scale_span, lut,
                       entry, step, n_all, length_all, offset_all, rows, k_first, k_last, sd,
                       cutoff_tol, use_skip, dist, m0, m1, m2, msize, ptable, psize, pbreaks,
                       pstarts, pscales, plength, keys64, cols64, substeps, ref64, C_out, O_out):
        # pre-integrated accumulate: _march's segments in blocks, the densities of a block's
        # nb + 1 segment ends at once (_block_densities from index k - 1: the entry point for
        # k = 0), then each segment's table lookup (or direct integral) and compositing
        B = _BLOCK
        geo = _geometry(nx, ny, nz, sx, sy, sz)
        dens, fxs, fys, fzs, bs = _block_buffers(B + 1)
        cv = np.empty((8, B + 1), flat.dtype)
        vals = np.empty(4, np.float32)
        E = np.empty(3)
        for i in range(rows.shape[0]):
            n, L, off, ex, ey, ez, qx, qy, qz, s_last, seg_last = _ray(
                rows[i], entry, step, n_all, length_all, offset_all, sd)
            k = k_first[i]
            stop = k_last[i]
            T = 1.0
            Cr = 0.0
            Cg = 0.0
            Cb = 0.0
            done = False
            while k < stop and not done:
                if use_skip:
                    # as _march: jump from the front of segment k
                    sf = np.float32(0.0) if k == 0 else _position(k - 1, off, sd, n, L)
                    kn = _jump(dist, m0, m1, m2, msize, ex, ey, ez, qx, qy, qz, sf,
                               ex + sf * qx, ey + sf * qy, ez + sf * qz, sd, off, k)
                    if kn > k:
                        k = kn
                        continue
                nb = min(B, stop - k)
                _block_densities(flat, lut, geo, k - 1, nb + 1, n, off, sd, s_last, ex, ey, ez,
                                 qx, qy, qz, low, span, fxs, fys, fzs, bs, dens, cv)
                for j in range(nb):
                    d_front = dens[j]
                    d = dens[j + 1]
                    seg = seg_last if k + j == n - 1 else sd
                    if seg != plength:     # (= PreintegrationTable.segments)
                        tau = min(_segment_direct(keys64, cols64, np.float64(d_front),
                                                  np.float64(d), np.float64(seg), ref64,
                                                  substeps, E), 80.0)
                        e0, e1, e2 = E[0], E[1], E[2]
                    else:
                        e0, e1, e2, tau = _lookup(d_front, d, ptable, psize, pbreaks,
                                                  pstarts, pscales, vals)
                    a = -math.expm1(-tau)
                    Cr += T * e0
                    Cg += T * e1
                    Cb += T * e2
                    T = T * (1.0 - a)
                    if 1.0 - T >= cutoff_tol:
                        done = True
                        break
                k += nb
            C_out[i, 0] = Cr
            C_out[i, 1] = Cg
            C_out[i, 2] = Cb
            O_out[i] = 1.0 - T

    @njit(nogil=True, cache=True, fastmath=False, error_model="numpy",
          boundscheck=False)
    def _accumulate(flat, sx, sy, sz, nx, ny, nz, low, span, scale_low, scale_span, lut,
                    keys, wsc, base, delta, entry, step, n_all, length_all, offset_all,
                    rows, k_first, k_last, sd, cutoff_tol, correction, ref,
                    use_skip, dist, m0, m1, m2, msize, otable, use_box, box_lo, box_hi,
                    vec_table, C_out, O_out):
        # accumulate without pre-integration: the samples of _march (same float32
        # positions, densities and table values) in blocks of _BLOCK samples per ray, each
        # a few short loops without carried dependencies (positions, cell offsets and
        # fractions: vectorised; the 8 corners and trilinear densities; table intervals;
        # weights, opacities and colours), then one compositing loop, so the samples of a
        # block overlap in the core instead of waiting on one long chain per sample. Corner
        # reuse between samples of one cell was measured slower (its branch mispredicts).
        # Samples of zero table alpha get o = 0, which leaves C and T exactly as they are.
        # Jumps over empty macrocells are tried at each block's start; with ``use_box``
        # each ray's span inside the occupied box (box_lo, box_hi) is found here (as
        # render._occupied_span), else it is [k_first, k_last). ``otable`` (M + 1, K)
        # holds the corrected opacity of full-length segments on a grid of M steps across
        # each table interval (empty: compute it). Element offsets are unsigned (the
        # strides are non-negative, see _arguments): no wraparound code.
        B = _BLOCK
        zero = np.float32(0.0)
        one = np.float32(1.0)
        geo = _geometry(nx, ny, nz, sx, sy, sz)
        K = keys.shape[0]
        inv = np.float32(1.0 / msize)
        M = otable.shape[1] - 1
        use_table = correction and M > 0
        Mf = np.float32(M)
        uM1 = np.uint64(M + 1)
        uMm1 = np.uint64(max(M - 1, 0))
        # per table interval, one row: key, weight scale, then base and delta of a, r, g, b
        P = 10
        par = np.empty(K * P, np.float32)
        for q in range(K):
            par[q * P + 0] = keys[q]
            par[q * P + 1] = wsc[q]
            par[q * P + 2] = base[q, 3]
            par[q * P + 3] = delta[q, 3]
            for c in range(3):
                par[q * P + 4 + 2 * c] = base[q, c]
                par[q * P + 5 + 2 * c] = delta[q, c]
        # the opacity table by interval: ot[lo * (M + 1) + grid step]
        ot = otable.ravel()
        uP = np.uint64(P)
        dens, fxs, fys, fzs, bs = _block_buffers(B)
        cv = np.empty((8, B), flat.dtype)
        los = np.zeros(B, np.int64)
        ops = np.empty(B, np.float64)
        cr = np.empty(B, np.float32)
        cg = np.empty(B, np.float32)
        cb = np.empty(B, np.float32)
        # the vector table step (_table_block): the same parameters, row p holding
        # parameter p of every interval, and its per-lane outputs
        vec = vec_table and use_table and B == _LANES and K <= _LANES
        vtab = np.zeros(P * _LANES, np.float32)
        for q in range(K if vec else 0):
            for p in range(P):
                vtab[p * _LANES + q] = par[q * P + p]
        alphas = np.zeros(_LANES, np.float32)
        t0s = np.zeros(_LANES, np.int64)
        gfs = np.zeros(_LANES, np.float64)
        for i in range(rows.shape[0]):
            n, L, off, ex, ey, ez, qx, qy, qz, s_last, seg_last = _ray(
                rows[i], entry, step, n_all, length_all, offset_all, sd)
            if use_box:
                k, stop = _box_span(ex, ey, ez, qx, qy, qz, box_lo, box_hi, sd, n)
            else:
                k = k_first[i]
                stop = k_last[i]
            T = 1.0
            Cr = 0.0
            Cg = 0.0
            Cb = 0.0
            done = False
            while k < stop and not done:
                if use_skip:
                    # jump while the block's first sample lies in an empty macrocell
                    s = s_last if k == n - 1 else (np.float32(k) + off) * sd
                    ux = ex + s * qx
                    uy = ey + s * qy
                    uz = ez + s * qz
                    cx = int(ux * inv) if ux > 0 else 0
                    cy = int(uy * inv) if uy > 0 else 0
                    cz = int(uz * inv) if uz > 0 else 0
                    cx = min(cx, m0 - 1)
                    cy = min(cy, m1 - 1)
                    cz = min(cz, m2 - 1)
                    if dist[(cx * m1 + cy) * m2 + cz] > 0:
                        kn = _jump(dist, m0, m1, m2, msize, ex, ey, ez, qx, qy, qz,
                                   s, ux, uy, uz, sd, off, k)
                        if kn > k:
                            k = kn
                            continue
                nb = min(B, stop - k)
                # 1. positions and trilinear densities (as sampling._Sampler.at)
                _block_densities(flat, lut, geo, k, nb, n, off, sd, s_last, ex, ey, ez, qx, qy, qz,
                                 low, span, fxs, fys, fzs, bs, dens, cv)
                los[:nb] = 0
                # 2. the table interval of each density, as TransferFunction.channels
                for q in range(1, K):
                    kq = keys[q]
                    for j in range(nb):
                        los[j] += dens[j] >= kq
                # 3. weight, opacity (corrected) and colour of each sample
                if vec:
                    # weights, alphas, colours and table positions of all lanes at once,
                    # then the opacity table's interpolation per sample
                    _table_block(dens, los, vtab, Mf, uMm1, uM1, alphas, cr, cg, cb, t0s, gfs)
                    for j in range(nb):
                        t0 = t0s[j]
                        o0 = ot[t0]
                        o = o0 + (ot[t0 + 1] - o0) * gfs[j]
                        ops[j] = o if alphas[j] != zero else 0.0
                elif use_table:
                    # full-length samples (all but a ray's last) interpolate the opacity
                    # table: one branch-free loop, the last sample fixed after it
                    for j in range(nb):
                        pl = np.uint64(los[j]) * uP
                        w = (dens[j] - par[pl]) * par[pl + np.uint64(1)]
                        w = min(max(w, zero), one)
                        alpha = par[pl + np.uint64(3)] * w + par[pl + np.uint64(2)]
                        g = w * Mf
                        gi = min(np.uint64(g), uMm1)
                        gf = np.float64(g - np.float32(gi))
                        t0 = np.uint64(los[j]) * uM1 + gi
                        o0 = ot[t0]
                        o = o0 + (ot[t0 + np.uint64(1)] - o0) * gf
                        ops[j] = o if alpha != zero else 0.0
                        cr[j] = par[pl + np.uint64(5)] * w + par[pl + np.uint64(4)]
                        cg[j] = par[pl + np.uint64(7)] * w + par[pl + np.uint64(6)]
                        cb[j] = par[pl + np.uint64(9)] * w + par[pl + np.uint64(8)]
                if use_table and k + nb == n:
                    j = nb - 1
                    pl = np.uint64(los[j]) * uP
                    w = (dens[j] - par[pl]) * par[pl + np.uint64(1)]
                    w = min(max(w, zero), one)
                    alpha = par[pl + np.uint64(3)] * w + par[pl + np.uint64(2)]
                    o = _corrected(alpha, los[j], w, seg_last, sd, ref, ot, M, use_table)
                    ops[j] = o if alpha != zero else 0.0
                for j in range(nb if not use_table else 0):
                    d = dens[j]
                    pl = np.uint64(los[j]) * uP
                    w = (d - par[pl]) * par[pl + np.uint64(1)]
                    w = min(max(w, zero), one)
                    alpha = par[pl + np.uint64(3)] * w + par[pl + np.uint64(2)]
                    kk = k + j
                    if correction:
                        seg = seg_last if kk == n - 1 else sd
                        o = _corrected(alpha, los[j], w, seg, sd, ref, ot, M, use_table)
                    else:
                        o = np.float64(alpha)
                    # o = 0 (zero alpha) leaves C and T exactly as they are
                    ops[j] = o if alpha != zero else 0.0
                    cr[j] = par[pl + np.uint64(5)] * w + par[pl + np.uint64(4)]
                    cg[j] = par[pl + np.uint64(7)] * w + par[pl + np.uint64(6)]
                    cb[j] = par[pl + np.uint64(9)] * w + par[pl + np.uint64(8)]
                # 4. composite front to back
                for j in range(nb):
                    o = ops[j]
                    wgt = T * o
                    Cr += wgt * cr[j]
                    Cg += wgt * cg[j]
                    Cb += wgt * cb[j]
                    T = T * (1.0 - o)
                    if 1.0 - T >= cutoff_tol:
                        done = True
                        break
                k += nb
            C_out[i, 0] = Cr
            C_out[i, 1] = Cg
            C_out[i, 2] = Cb
            O_out[i] = 1.0 - T

    @njit(**_inline)
    def _plane_t(offset, m, spacing, o, d):
        return (offset + m * spacing - o) / d

    @njit(**_inline)
    def _cuts(o, d, ta, tb, spacing, offset, shape, buf, walk, t_next):
        # = sampling._cut_at_planes for one interval, without a sort: ta, then the t of the
        # crossings of the planes offset + m * spacing inside (ta, tb) in order (the three
        # axes' sequences merged: each is monotone in t), then tb, into buf; returns the count.
        # walk (3, 3) int64 and t_next (3,) are scratch: each axis' next plane, last plane
        # and step, and the t of its next crossing
        m_next = walk[0]
        m_end = walk[1]
        m_step = walk[2]
        for a in range(3):
            t_next[a] = np.inf
            if d[a] == 0.0:
                continue
            ua = o[a] + ta * d[a]
            ub = o[a] + tb * d[a]
            lo = min(ua, ub)
            hi = max(ua, ub)
            m_top = (shape[a] - offset) / spacing
            m_lo = np.int64(min(max(math.floor((lo - offset) / spacing) + 1, 0.0), m_top))
            m_hi = np.int64(min(max(math.ceil((hi - offset) / spacing) - 1, -1.0), m_top))
            if m_hi < m_lo:
                continue
            if d[a] > 0.0:
                m_next[a], m_end[a], m_step[a] = m_lo, m_hi, 1
            else:
                m_next[a], m_end[a], m_step[a] = m_hi, m_lo, -1
            t_next[a] = _plane_t(offset, m_next[a], spacing, o[a], d[a])
        buf[0] = ta
        count = 1
        while True:
            a = 0
            if t_next[1] < t_next[a]:
                a = 1
            if t_next[2] < t_next[a]:
                a = 2
            t = t_next[a]
            if t == np.inf:
                break
            if m_next[a] == m_end[a]:
                t_next[a] = np.inf
            else:
                m_next[a] += m_step[a]
                t_next[a] = _plane_t(offset, m_next[a], spacing, o[a], d[a])
            if t > ta and t < tb:
                buf[count] = t
                count += 1
        buf[count] = tb
        return count + 1

    @njit(**_inline)
    def _corner(data, ix, iy, iz, low, span, lut):
        # = (float64(v) - low) / span; a table lookup of that value for uint8 volumes
        if lut is not None:
            return lut[data[ix, iy, iz]]
        return (np.float64(data[ix, iy, iz]) - low) / span

    @njit(**_inline)
    def _axis_weights(o, d, ta, tb, tm, n):
        # = reference._cell_cubics along one axis: the lower and upper voxel of the piece's
        # cell and the upper voxel's weight p + q s (s in [0, 1] across the piece)
        top = n - 1.0
        pm = min(max(o + tm * d - 0.5, 0.0), top)
        i = min(max(math.floor(pm), 0.0), max(n - 2.0, 0.0))
        i0 = np.int64(i)
        pa = min(max(o + ta * d - 0.5, 0.0), top) - i
        pb = min(max(o + tb * d - 0.5, 0.0), top) - i
        return i0, min(i0 + 1, np.int64(n) - 1), pa, pb - pa

    @njit(**_inline)
    def _line(a0, a1, p, q):
        # c(s) = a0 + (p + q s)(a1 - a0) along x, as (constant, slope)
        return a0 + p * (a1 - a0), q * (a1 - a0)

    @njit(**_inline)
    def _quadratic(l0, s0, l1, s1, py, qy):
        # two x lines of one z layer, blended along y: a quadratic in s
        u0 = l1 - l0
        u1 = s1 - s0
        return l0 + py * u0, s0 + (py * u1 + qy * u0), qy * u1

    @njit(**_inline)
    def _piece_maximum(data, low, span, lut, o, d, ta, tb, shape, top):
        # = maxima._cubic_maxima for one piece inside one cell of every axis: the density
        # cubic of reference._cell_cubics (in its order of operations), its largest clipped
        # value at the ends and at the roots of its derivative (reference._critical_points).
        # Returns -1 when the cell's 8 voxels (which bound the trilinear values inside, up
        # to rounding: hence the margin) cannot exceed ``top``: the cubic is not needed
        tm = 0.5 * (ta + tb)
        x0, x1, px, qx = _axis_weights(o[0], d[0], ta, tb, tm, shape[0])
        y0, y1, py, qy = _axis_weights(o[1], d[1], ta, tb, tm, shape[1])
        z0, z1, pz, qz = _axis_weights(o[2], d[2], ta, tb, tm, shape[2])
        v000 = _corner(data, x0, y0, z0, low, span, lut)
        v100 = _corner(data, x1, y0, z0, low, span, lut)
        v010 = _corner(data, x0, y1, z0, low, span, lut)
        v110 = _corner(data, x1, y1, z0, low, span, lut)
        v001 = _corner(data, x0, y0, z1, low, span, lut)
        v101 = _corner(data, x1, y0, z1, low, span, lut)
        v011 = _corner(data, x0, y1, z1, low, span, lut)
        v111 = _corner(data, x1, y1, z1, low, span, lut)
        hi = max(max(max(v000, v100), max(v010, v110)), max(max(v001, v101), max(v011, v111)))
        if hi + 1e-9 <= top:
            return -1.0
        l0, s0 = _line(v000, v100, px, qx)
        l1, s1 = _line(v010, v110, px, qx)
        a0, a1, a2 = _quadratic(l0, s0, l1, s1, py, qy)
        l0, s0 = _line(v001, v101, px, qx)
        l1, s1 = _line(v011, v111, px, qx)
        b0, b1, b2 = _quadratic(l0, s0, l1, s1, py, qy)
        v0 = b0 - a0
        v1 = b1 - a1
        v2 = b2 - a2
        c0 = a0 + pz * v0
        c1 = a1 + (pz * v1 + qz * v0)
        c2 = a2 + (pz * v2 + qz * v1)
        c3 = qz * v2
        best = max(min(c0, 1.0), 0.0)
        best = max(best, min(max(((c3 + c2) + c1) + c0, 0.0), 1.0))
        # interior extremes: roots of 3 c3 s^2 + 2 c2 s + c1 in (0, 1)
        A = 3.0 * c3
        Bq = 2.0 * c2
        disc = Bq * Bq - 4.0 * A * c1
        r1 = np.nan
        r2 = np.nan
        if A != 0.0:
            if disc >= 0.0:
                sq = math.sqrt(disc)
                qq = -0.5 * (Bq + (sq if Bq >= 0 else -sq))
                r1 = qq / A
                if qq != 0.0:
                    r2 = c1 / qq
        elif Bq != 0.0:
            r1 = -c1 / Bq
        for r in (r1, r2):
            if r > 0.0 and r < 1.0:
                v = ((c3 * r + c2) * r + c1) * r + c0
                best = max(best, min(max(v, 0.0), 1.0))
        return best

    @njit(nogil=True, cache=True, fastmath=False, error_model="numpy", boundscheck=False)
    def _exact_maxima(data, low, span, lut, oi, di, t_in, t_out, rows, cmax, size, shape,
                      best):
        # = maxima._chunk_maxima's walk for rays ``rows`` (hits): each ray's chord is cut at
        # the macrocell planes; the intervals whose bound (the macrocell maximum + 1e-6)
        # exceeds the ray's best value so far are taken highest bound first, cut at the
        # voxel-centre planes, and each cubic piece's exact maximum raises the best
        cap = 2
        for a in range(3):
            cap += np.int64(shape[a] / size) + 3
        walk = np.empty((3, 3), np.int64)
        t_next = np.empty(3)
        ts = np.empty(cap)
        order = np.empty(cap, np.int64)
        mt = np.empty(cap)
        mb = np.empty(cap)
        inner = np.empty(np.int64(size) * 3 + 8)
        cshape = cmax.shape
        for i in range(rows.shape[0]):
            r = rows[i]
            o = oi[r]
            d = di[r]
            m = _cuts(o, d, t_in[r], t_out[r], size, 0.0, shape, ts, walk, t_next)
            nv = 0
            for j in range(m - 1):
                ta = ts[j]
                tb = ts[j + 1]
                if not tb > ta:
                    continue
                tm = 0.5 * (ta + tb)
                cx = min(max(math.floor((o[0] + tm * d[0]) / size), 0.0), cshape[0] - 1.0)
                cy = min(max(math.floor((o[1] + tm * d[1]) / size), 0.0), cshape[1] - 1.0)
                cz = min(max(math.floor((o[2] + tm * d[2]) / size), 0.0), cshape[2] - 1.0)
                mb[nv] = np.float64(cmax[np.int64(cx), np.int64(cy), np.int64(cz)]) + 1e-6
                mt[nv] = ta
                ts[nv] = tb     # (j + 1 > nv: not read again)
                nv += 1
            # highest bound first (an insertion sort: a handful of intervals, no allocation)
            for j in range(nv):
                order[j] = j
                h = j
                while h > 0 and mb[order[h - 1]] < mb[j]:
                    order[h] = order[h - 1]
                    h -= 1
                order[h] = j
            top = best[r]
            for jj in range(nv):
                j = order[jj]
                if not mb[j] > top:
                    break
                n_in = _cuts(o, d, mt[j], ts[j], 1.0, 0.5, shape, inner, walk, t_next)
                for h in range(n_in - 1):
                    if inner[h + 1] > inner[h]:
                        top = max(top, _piece_maximum(data, low, span, lut, o, d, inner[h],
                                                      inner[h + 1], shape, top))
            best[r] = top


    @njit(**_opts)
    def _camera_rays(start, stop, W, H, S, sub, hw, hh, rot, pos, m, shape, sd, merge_tol,
                     origins, directions, t_in, t_out, hit, length, n, entry, step):
        # = Camera.pixel_rays, then render._Rays for rays [start, stop), in the same float64
        # operations in the same order (sampling._affine, intersect_box, sample_count), so
        # the rays are bit for bit those of the NumPy path
        o = np.empty(3)
        d = np.empty(3)
        oi = np.empty(3)
        di = np.empty(3)
        for p in range(start, stop):
            pix = p // S
            k = p - pix * S
            row = pix // W
            col = pix - row * W
            rf = np.float64(row) + sub[k, 0]
            cf = np.float64(col) + sub[k, 1]
            x = (cf / W * 2.0 - 1.0) * hw
            y = (1.0 - rf / H * 2.0) * hh
            for a in range(3):
                d[a] = x * rot[a, 0] + y * rot[a, 1] - rot[a, 2]
            norm = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
            for a in range(3):
                d[a] = d[a] / norm
            norm = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
            for a in range(3):
                d[a] = d[a] / norm
                o[a] = pos[a]
                origins[p, a] = o[a]
                directions[p, a] = d[a]
            for a in range(3):
                oi[a] = o[0] * m[a, 0] + o[1] * m[a, 1] + o[2] * m[a, 2] + m[a, 3]
                di[a] = d[0] * m[a, 0] + d[1] * m[a, 1] + d[2] * m[a, 2]
            lo_t = -np.inf
            hi_t = np.inf
            for a in range(3):
                if di[a] == 0.0:
                    if oi[a] >= 0.0 and oi[a] <= shape[a]:
                        tmin = -np.inf
                        tmax = np.inf
                    else:
                        tmin = np.inf
                        tmax = -np.inf
                else:
                    t1 = (0.0 - oi[a]) / di[a]
                    t2 = (shape[a] - oi[a]) / di[a]
                    tmin = min(t1, t2)
                    tmax = max(t1, t2)
                lo_t = max(lo_t, tmin)
                hi_t = min(hi_t, tmax)
            ti = max(lo_t, 0.0)
            to = hi_t
            h = to > ti
            if not h:
                ti = 0.0
                to = 0.0
            t_in[p] = ti
            t_out[p] = to
            hit[p] = h
            L = to - ti
            length[p] = L
            if L > 0:
                n[p] = max(np.int64(math.ceil(L / sd - merge_tol)), 1)
            else:
                n[p] = 0
            for a in range(3):
                entry[p, a] = np.float32(oi[a] + ti * di[a])
                step[p, a] = np.float32(di[a])


class CameraRays:
    """Fills rays ``[start, stop)`` of a ``render._Rays.allocate`` (pixel-major, s*s sub-rays
    each) exactly as ``render._Rays(volume, *camera.pixel_rays(s), settings)`` would, chunk
    by chunk (:meth:`fill`); the camera's and the volume's constants are prepared once."""

    def __init__(self, camera, supersampling, volume, settings):
        from .sampling import _MERGE_TOLERANCE
        hw = camera.screen_half_width
        self.settings = settings
        self.args = (camera.width, camera.height, int(supersampling) ** 2,
                     camera.subpixel_offsets(supersampling), hw,
                     hw * camera.height / camera.width, camera.rotation, camera.position,
                     volume.world_to_index(), np.asarray(volume.shape, np.float64),
                     float(settings.sample_distance), _MERGE_TOLERANCE)

    def fill(self, rays, start, stop):
        from .render import _offsets
        _camera_rays(int(start), int(stop), *self.args, rays.origins, rays.directions,
                     rays.t_in, rays.t_out, rays.hit, rays.length, rays.n, rays.entry,
                     rays.step)
        part = slice(start, stop)
        rays.offset[part] = _offsets(rays.origins[part], rays.directions[part], self.settings)


class _Kernel:
    """The compiled kernels for one render: the arguments that do not depend on the chunk
    are prepared once (the first chunk, under a lock), not in every worker for every chunk,
    so the workers hold the GIL as little as possible."""

    def __init__(self):
        self._lock = threading.Lock()
        self._args = None

    def __call__(self, volume, tf, rays, settings, chunk, skip, stop):
        """Composite rays ``chunk``; returns C (R, 3), O (R,), value (R,) as march does."""
        from .render import RenderCancelled, _occupied_span

        if stop is not None and stop.is_set():
            raise RenderCancelled()
        with self._lock:
            if self._args is None:
                self._args = _arguments(volume, tf, settings, skip)
        a = self._args
        chunk = np.asarray(chunk, np.int64)
        R = chunk.size
        C = np.zeros((R, 3), np.float32)
        O = np.zeros(R, np.float32)
        value = np.zeros(R, np.float32)
        n = rays.n[chunk]
        k_first = np.zeros(R, np.int64)
        k_last = n.astype(np.int64)
        if skip is not None and not a["use_box"]:
            k_first, k_last = _occupied_span(skip, rays, chunk, a["sd"], k_last)
        vol = a["volume"]
        if a["preint_blocks"]:
            _preintegrated(*vol, rays.entry, rays.step, rays.n, rays.length, rays.offset, chunk,
                           k_first, k_last, a["sd"], a["cutoff"], *a["skip"], *a["preint"][1:],
                           C, O)
        elif a["reduce"]:
            _reduce(*vol, rays.entry, rays.step, rays.n, rays.length, rays.offset, chunk,
                    k_first, k_last, a["sd"], a["method"], value)
        elif a["fused"]:
            _accumulate(*vol, *a["table"], rays.entry, rays.step, rays.n, rays.length,
                        rays.offset, chunk, k_first, k_last, a["sd"], a["cutoff"],
                        a["correction"], a["ref"], *a["skip"], a["otable"], a["use_box"],
                        a["box_lo"], a["box_hi"], a["vec_table"], C, O)
        else:
            _march(*vol, *a["table"], rays.entry, rays.step, rays.n, rays.length, rays.offset,
                   chunk, k_first, k_last, a["method"], a["sd"], a["cutoff"], a["Y"],
                   a["correction"], a["ref"], *a["skip"], *a["preint"], a["otable"], C, O,
                   value)
        method = a["method"]
        if method in (1, 2):
            rgba = tf.premultiplied(value)
            C, O = rgba[:, :3].copy(), rgba[:, 3].copy()
        elif method == 3:
            rgba = np.where((value > 0)[:, None], a["hit_c"], a["miss_c"]).astype(np.float32)
            C, O = rgba[:, :3].copy(), rgba[:, 3].copy()
        # rays without samples (a zero-length chord) keep the background
        empty = n == 0
        if empty.any():
            C[empty] = 0.0
            O[empty] = 0.0
        return C, O, value


def _arguments(volume, tf, settings, skip):
    """The kernels' arguments that are the same for every chunk of a render."""
    from .compositing import cutoff_threshold, opacity_table
    from .sampling import _Sampler

    sampler = _Sampler.of(volume)
    sd = np.float32(settings.sample_distance)
    method = METHOD_IDS[settings.method]
    fused = method == 0 and not settings.preintegrating and min(sampler.strides) >= 0
    reduce = method in (1, 2) and min(sampler.strides) >= 0
    preint_blocks = method == 0 and settings.preintegrating and min(sampler.strides) >= 0
    # the fused kernel finds each ray's span inside the occupied box itself
    use_box = fused and skip is not None and skip.box is not None
    if use_box:
        box_lo = np.asarray(skip.box[0], np.float64) - 1e-3
        box_hi = np.asarray(skip.box[1], np.float64) + 1e-3
    else:
        box_lo = box_hi = np.zeros(3)
    if skip is not None:
        skip_args = (True, skip.flat_distance.astype(np.int64), *skip.cells.shape,
                     int(skip.size))
    else:
        skip_args = (False, np.zeros(1, np.int64), 1, 1, 1, 8)
    if settings.preintegrating:
        from .preintegration import table_for
        table = table_for(tf, settings.sample_distance, settings.reference_distance)
        grid = (table._flat, table.size, table.breaks, table.starts, table.scales)
        plength, substeps = table._length32, table.substeps
    else:
        grid = (np.zeros((4, 4), np.float32), 2, np.float32([0, 1]), np.zeros(1, np.float32),
                np.ones(1, np.float32))
        plength, substeps = np.float32(0), 1
    keys64 = np.array([r[0] for r in tf.rows], np.float64)
    cols64 = np.array([r[1] for r in tf.rows], np.float64)
    st, sh = sampler.strides, sampler.shape
    Y = np.float32(settings.density_matching_value)
    return dict(
        volume=(sampler.flat, st[0], st[1], st[2], sh[0], sh[1], sh[2], sampler.low,
                sampler.span, bool(sampler.low != 0.0), bool(sampler.span != 1.0),
                _U8 if sampler.flat.dtype == np.uint8 else None),
        table=(tf.keys, tf._w_scale, np.ascontiguousarray(np.stack(tf._base, axis=1)),
               np.ascontiguousarray(np.stack(tf._delta, axis=1))),
        sd=sd, method=method, fused=fused, reduce=reduce, preint_blocks=preint_blocks,
        use_box=use_box, box_lo=box_lo, box_hi=box_hi,
        cutoff=cutoff_threshold(settings), Y=Y,
        correction=bool(settings.opacity_correction),
        ref=np.float32(settings.reference_distance), skip=skip_args,
        preint=(settings.preintegrating, *grid, np.float32(plength), keys64, cols64,
                int(substeps), float(settings.reference_distance)),
        otable=opacity_table(tf, sd, settings.reference_distance),
        vec_table=_VEC_TABLE,
        hit_c=tf.premultiplied(Y), miss_c=tf.premultiplied(np.float32(0.0)))