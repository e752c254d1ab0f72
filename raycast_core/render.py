"""Whole-image rendering: all rays at once, in float32 chunks, on threads."""

import os
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from .compositing import method_state
from .sampling import Macrocells, _Sampler, _to_index, intersect_box, sample_count
from .settings import Settings

__all__ = ["render", "render_rays", "engine_used", "RenderCancelled"]

# samples per block of (rays x consecutive samples): keeps the temporaries cache-sized
_BLOCK_SAMPLES = 1 << 17
_CHUNK_RAYS = 4096


class RenderCancelled(Exception):
    """Raised by :func:`render` when its ``cancel`` callback returns True."""


class _Rays:
    """Rays in the volume's index space, with their chords, sample counts and offsets.

    Sample k (0-based) of a ray sits ``s_k = (k + offset) * sample_distance`` past the entry
    point (the last one at ``(n - 1) * sample_distance + offset * last_length``): offset 0.5
    is the design's midpoint; jitter gives each ray its own offset in [0, 1); pre-integration
    samples the back end of each segment (offset 1) and the entry point.
    """

    def __init__(self, volume, origins, directions, settings):
        o = np.asarray(origins, dtype=np.float64).reshape(-1, 3)
        d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
        if not (np.all(np.isfinite(o)) and np.all(np.isfinite(d))):
            raise ValueError("ray origins and directions must be finite")
        # summed left to right, as the compiled set-up (_numba.CameraRays) does
        x, y, z = d[:, 0], d[:, 1], d[:, 2]
        norm = np.sqrt(x * x + y * y + z * z)[:, None]
        if np.any(norm == 0):
            raise ValueError("ray directions must be non-zero")
        self.origins = o
        self.directions = d / norm
        o_idx, d_idx = _to_index(volume, self.origins, self.directions)
        self.t_in, self.t_out, self.hit = intersect_box(
            o_idx, d_idx, np.zeros(3), np.asarray(volume.shape, dtype=np.float64))
        self.length = self.t_out - self.t_in
        self.n = sample_count(self.length, settings.sample_distance)
        # march from the entry point: float32 offsets stay precise for far cameras
        self.entry = (o_idx + self.t_in[:, None] * d_idx).astype(np.float32)
        self.step = d_idx.astype(np.float32)
        self.offset = _offsets(self.origins, self.directions, settings)

    @classmethod
    def allocate(cls, count):
        """Uninitialised arrays for ``count`` rays, filled chunk by chunk (by
        :class:`raycast_core._numba.CameraRays`) as :meth:`__init__` would fill them."""
        self = cls.__new__(cls)
        self.origins = np.empty((count, 3))
        self.directions = np.empty((count, 3))
        self.t_in = np.empty(count)
        self.t_out = np.empty(count)
        self.hit = np.empty(count, bool)
        self.length = np.empty(count)
        self.n = np.empty(count, np.int64)
        self.entry = np.empty((count, 3), np.float32)
        self.step = np.empty((count, 3), np.float32)
        self.offset = np.empty(count, np.float32)
        return self

    def positions(self, rows, k, sd):
        """``s_k`` (float32, shape of ``k``) of rays ``rows`` for sample indices ``k``
        (broadcast (B, R) against rows (R,)); k = -1 is the entry point (for offset 1)."""
        off = self.offset[rows]
        n = self.n[rows]
        s = k.astype(np.float32)
        s += off
        s *= sd
        ends = (n - 1)[None, :] == k
        if ends.any():
            b, r = np.nonzero(ends)
            m = rows[r]
            last_start = (self.n[m] - 1) * float(sd)
            s[b, r] = last_start + self.offset[m] * (self.length[m] - last_start)
        return s

    def last_length(self, rows, sd):
        return self.length[rows] - (self.n[rows] - 1) * float(sd)


def _offsets(origins, directions, settings):
    """Per-ray sample offsets (float32, (N,)): see :class:`_Rays`."""
    if settings.preintegrating:
        return np.ones(len(origins), np.float32)
    if settings.jittering:
        return jitter_offsets(origins, directions, settings.jitter_seed)
    return np.full(len(origins), 0.5, np.float32)


def jitter_offsets(origins, directions, seed=0):
    """Per-ray offsets in [0, 1) from a hash of the ray (quantised to 2^-24) and ``seed``.

    The same ray gives the same offset whichever batch it is cast in, so ``render`` and
    ``cast_ray`` agree under jitter.
    """
    q = np.round(np.concatenate([origins, directions], axis=1) * float(1 << 24))
    q = q.astype(np.int64).view(np.uint64)
    h = np.full(len(q), np.uint64((0x9E3779B97F4A7C15 * (int(seed) + 1)) % (1 << 64)))
    with np.errstate(over="ignore"):
        for c in range(q.shape[1]):
            h = _splitmix(h ^ q[:, c])
    u = (h >> np.uint64(40)).astype(np.float64) / float(1 << 24)
    return np.minimum(u, 1.0 - 2.0 ** -24).astype(np.float32)


def _splitmix(z):
    z = z + np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


class EmptySpace:
    """Macrocells that cannot change a ray's C or O, and how far each is from one that can.

    ``occupied`` (per macrocell) is False where every sample (or, pre-integrated, every
    segment) inside gives zero opacity (accumulate) or stays below the matching value
    (first). ``distance`` is the Chebyshev distance, in macrocells, to the nearest occupied
    one: all cells of the cube of half-width ``distance - 1`` around an empty cell are empty,
    so a ray can jump to where it leaves that cube. ``box`` bounds all occupied cells (index
    space), or None when none is.
    """

    def __init__(self, cells, occupied):
        self.cells = cells
        self.occupied = occupied
        self.flat_distance = _chebyshev_distance(occupied).ravel()
        self.size = cells.size
        if occupied.any():
            lo, hi = [], []
            for a in range(3):
                where = np.flatnonzero(occupied.any(axis=tuple(b for b in range(3) if b != a)))
                lo.append(where.min())
                hi.append(where.max() + 1)
            self.box = (np.array(lo, np.float64) * cells.size, np.array(hi, np.float64) * cells.size)
        else:
            self.box = None

    def advance(self, rays, rows, k_next, lead, sd):
        """Per ray, the first sample index at or after ``k_next`` that may matter, found by
        jumping out of the empty cube around the ray's current point (one jump)."""
        k_point = k_next - lead
        s = rays.positions(rows, k_point[None, :], sd)[0]
        p = rays.entry[rows] + s[:, None] * rays.step[rows]
        size = np.float32(self.size)
        c = np.floor(p / size).astype(np.intp)
        shape = np.asarray(self.cells.shape)
        np.clip(c, 0, shape - 1, out=c)
        D = self.flat_distance.take((c[:, 0] * shape[1] + c[:, 1]) * shape[2] + c[:, 2])
        empty = D > 0
        if not empty.any():
            return k_next
        e = np.flatnonzero(empty)
        De = D[e, None].astype(np.float64)
        ce = c[e].astype(np.float64)
        margin = 1e-3
        lo = (ce - De + 1.0) * self.size + margin
        hi = (ce + De) * self.size - margin
        pe = p[e].astype(np.float64)
        de = rays.step[rows[e]].astype(np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(de > 0, (hi - pe) / de, np.where(de < 0, (lo - pe) / de, np.inf))
        t_exit = s[e].astype(np.float64) + np.maximum(t.min(axis=1), 0.0)
        k_new = np.ceil(t_exit / float(sd) - rays.offset[rows[e]].astype(np.float64))
        k_new = np.minimum(k_new, np.iinfo(np.int64).max // 2).astype(np.int64)
        out = k_next.copy()
        out[e] = np.maximum(k_new, k_next[e])
        return out


def _chebyshev_distance(occupied):
    """Chebyshev distance (in cells) from each cell to the nearest occupied one (0 there);
    255 at most (and where nothing is occupied)."""
    reached = occupied.copy()
    dist = np.where(occupied, 0, 255).astype(np.int16)
    k = 0
    while not reached.all() and k < 254:
        k += 1
        grown = reached.copy()
        for a in range(3):
            g = grown.copy()
            lo = [slice(None)] * 3
            hi = [slice(None)] * 3
            lo[a], hi[a] = slice(1, None), slice(None, -1)
            g[tuple(lo)] |= grown[tuple(hi)]
            g[tuple(hi)] |= grown[tuple(lo)]
            grown = g
        if not grown.any():
            break
        dist[grown & ~reached] = k
        reached = grown
    return dist


def _occupancy(volume, tf, settings):
    """The :class:`EmptySpace` of a render, or None when nothing is skipped."""
    if settings.method not in ("accumulate", "first"):
        return None  # average and maximum need every density
    cells = Macrocells.of(volume)
    eps = np.float32(1e-5)  # float32 trilinear may step an ulp outside the voxel range
    lo, hi = cells.min - eps, cells.max + eps
    if settings.method == "first":
        occupied = cells.max >= np.float32(settings.density_matching_value) - eps
    elif settings.preintegrating:
        occupied = _preintegrated_occupancy(tf, settings, lo, hi)
    else:
        occupied = tf.max_opacity_between(lo, hi) > 0
    if occupied.all():
        return None
    return EmptySpace(cells, occupied)


def _preintegrated_occupancy(tf, settings, lo, hi):
    """Pre-integrated segments span the densities of every cell they cross, so cells are
    empty only together: those whose table entries lie in the one clear run of densities
    (alpha 0 on the whole run) that holds the most cells."""
    from .preintegration import table_for
    table = table_for(tf, settings.sample_distance, settings.reference_distance)
    i_lo = np.floor(table.coordinates(np.clip(lo, 0, 1))).astype(np.intp)
    i_hi = np.ceil(table.coordinates(np.clip(hi, 0, 1))).astype(np.intp)
    best, best_count = None, 0
    for a, b in table.clear_index_runs():
        inside = (i_lo >= a) & (i_hi <= b)
        count = int(inside.sum())
        if count > best_count:
            best, best_count = inside, count
    if best is None:
        return np.ones(lo.shape, bool)
    return ~best


def _occupied_span(skip, rays, rows, sd, n):
    """Per ray, the range of sample indices inside the box around all occupied macrocells.

    Samples outside it lie in empty macrocells, so skipping them changes nothing.
    """
    k_stop = n.copy()
    if skip.box is None:
        return k_stop, k_stop  # nothing to sample at all
    lo, hi = skip.box
    e = rays.entry[rows].astype(np.float64)
    d = rays.step[rows].astype(np.float64)
    # from the entry point: s in [s_in, s_out] is inside the occupied box
    s_in, s_out, hit = intersect_box(e, d, lo - 1e-3, hi + 1e-3)
    k_next = np.where(hit, np.floor(s_in / float(sd)) - 1, k_stop).astype(np.int64)
    np.maximum(k_next, 0, out=k_next)
    k_end = np.where(hit, np.ceil(s_out / float(sd)) + 1, 0).astype(np.int64)
    return k_next, np.minimum(k_stop, k_end)


class Marched:
    """What :func:`march` found for its rays (in the order of ``index``).

    C (R, 3), O (R,) float32: composited colour and opacity; term (R,): global index of the
    terminating sample or -1; blocks: per ray a list of per-block dicts (records only);
    hit_s (R,): for first, the refined hit's distance past the entry point (NaN: none).
    """

    def __init__(self, R, record):
        self.C = np.zeros((R, 3), np.float32)
        self.O = np.zeros(R, np.float32)
        self.term = np.full(R, -1, np.int64)
        self.blocks = [[] for _ in range(R)] if record else None
        self.hit_s = np.full(R, np.nan)
        self.value = np.zeros(R, np.float32)   # average: the mean; maximum: the peak density


def march(volume, tf, rays, settings, index, record=False, cancel_event=None, skip=None,
          hits=False):
    """Sample and composite rays ``index`` of ``rays``; returns :class:`Marched`.

    Blocks of B samples of many rays at once, sample-major (B, R). Finished rays leave the
    working set (their C and O are frozen, so the image is the same); with ``record`` and
    early ray termination off, terminated rays keep sampling so their later samples can be
    shown. ``skip`` (:class:`EmptySpace`) lets rays jump over empty macrocells (their
    samples have zero opacity, so C and O are exactly unchanged). ``hits`` (first): also
    place each hit as ``settings.hit_refinement`` says (always done with ``record``).
    """
    index = np.asarray(index)
    R = index.size
    out = Marched(R, record)
    sampler = _Sampler.of(volume)
    n_all = rays.n[index]
    active = np.flatnonzero(n_all > 0)
    state = method_state(active.size, settings, tf)
    lead = state.lead
    keep_sampling = record and not settings.early_ray_termination
    frozen = np.zeros(active.size, bool)  # terminated but still sampled (record only)
    sd = np.float32(settings.sample_distance)
    accumulate = settings.method == "accumulate"
    first = settings.method == "first"
    want_hits = first and (hits or record)
    # per ray: the next sample to take, and one past the last one that can matter
    k_next = np.zeros(active.size, np.int64)
    k_stop = n_all[active].copy()
    if skip is not None:
        k_next, k_stop = _occupied_span(skip, rays, index[active], sd, k_stop)
        alive = k_next < k_stop
        if not accumulate:
            # first: a ray that meets no occupied macrocell never matches, giving f(0)
            C, O = method_state(1, settings, tf).final()
            out.C[active[~alive]] = C[0]
            out.O[active[~alive]] = O[0]
        active, k_next, k_stop = active[alive], k_next[alive], k_stop[alive]
        state.compact(alive)
        frozen = frozen[alive]
    while active.size:
        if cancel_event is not None and cancel_event.is_set():
            raise RenderCancelled()
        rows_all = index[active]
        if skip is not None:
            # rays in empty space jump (up to 4 jumps a round); those that stop moving sample
            busy = np.zeros(active.size, bool)
            todo = np.flatnonzero(k_next < k_stop)
            for _ in range(4):
                if not todo.size:
                    break
                k_new = skip.advance(rays, rows_all[todo], k_next[todo], lead, sd)
                moved = k_new > k_next[todo]
                k_next[todo] = k_new
                busy[todo[~moved]] = True
                todo = todo[moved & (k_new < k_stop[todo])]
            busy = busy & (k_next < k_stop)
        else:
            busy = np.ones(active.size, bool)
        finished = k_next >= k_stop
        newly = np.zeros(active.size, bool)
        j_all = np.full(active.size, -1, np.int64)
        sel = np.flatnonzero(busy)
        B = 0
        if sel.size:
            B = int(np.clip(_BLOCK_SAMPLES // sel.size, 8, 1024 if record else 32))
            rows = rows_all[sel]
            k = k_next[sel][None, :] + np.arange(-lead, B)[:, None]     # (lead + B, Rb)
            s = rays.positions(rows, k, sd)
            valid = k[lead:] < k_stop[sel][None, :]
            lengths = np.full((B, sel.size), sd, np.float32)
            ends = (rays.n[rows] - 1)[None, :] == k[lead:]
            if ends.any():
                b, r = np.nonzero(ends)
                lengths[b, r] = rays.last_length(rows[r], sd)
            lengths *= valid
            u = [rays.entry[rows, a][None, :] + s * rays.step[rows, a][None, :] for a in range(3)]
            d = sampler.at(*u)
            rows_arg = slice(None) if sel.size == active.size else sel
            j, rec = state.step_rows(rows_arg, d, lengths, valid, record)
            j_all[sel] = j
            newly[sel] = (j >= 0) & ~frozen[sel]
            if record:
                for i, a in enumerate(active[sel]):
                    nv = int(valid[:, i].sum())
                    blk = {"t": rays.t_in[rows[i]] + s[lead:lead + nv, i].astype(np.float64),
                           "lengths": lengths[:nv, i].astype(np.float64),
                           "densities": d[lead:lead + nv, i],
                           **{key: v[:nv, i] for key, v in rec.items()}}
                    if lead:
                        blk["front_densities"] = d[:nv, i]
                    out.blocks[a].append(blk)
            finished[sel] = k_stop[sel] <= k_next[sel] + B
        if np.any(newly):
            hit = np.flatnonzero(newly)
            out.term[active[hit]] = k_next[hit] + j_all[hit]
            if accumulate:
                C, O = state.final()
                out.C[active[hit]] = C[hit]
                out.O[active[hit]] = O[hit]
            if want_hits:
                out.hit_s[active[hit]] = _refine_hits(sampler, rays, index[active[hit]],
                                                      k_next[hit] + j_all[hit], settings)
        if keep_sampling:
            frozen |= newly
            done = finished
        else:
            done = finished | newly
        if np.any(done):
            C, O = state.final()
            # accumulate's C and O were stored at termination; the others hold their value
            fin = done & ~(newly | frozen) if accumulate else done
            out.C[active[fin]] = C[fin]
            out.O[active[fin]] = O[fin]
            if hasattr(state, "value"):
                out.value[active[done]] = state.value()[done]
            keep = ~done
            active = active[keep]
            frozen = frozen[keep]
            k_next = k_next[keep]
            k_stop = k_stop[keep]
            busy = busy[keep]
            state.compact(keep)
        if B:
            k_next = k_next + np.where(busy, B, 0)
    return out


def _refine_hits(sampler, rays, rows, k, settings):
    """Distance past the entry point of first's hits: at sample ``k`` (none), or between
    sample k - 1 (the entry point for k = 0) and k: linear in the densities, or bisected."""
    sd = np.float32(settings.sample_distance)
    s_hit = rays.positions(rows, k[None, :], sd)[0].astype(np.float64)
    mode = settings.hit_refinement
    if mode == "none":
        return s_hit
    Y = np.float32(settings.density_matching_value)
    prev = k - 1
    s_prev = np.where(prev >= 0, rays.positions(rows, np.maximum(prev, 0)[None, :], sd)[0],
                      0.0).astype(np.float64)

    def density(sv):
        sv = sv.astype(np.float32)
        return sampler.at(*[rays.entry[rows, a] + sv * rays.step[rows, a] for a in range(3)])

    d_prev = density(s_prev)
    at_start = d_prev >= Y      # only possible at the entry point
    if mode == "linear":
        d_hit = density(s_hit)
        with np.errstate(divide="ignore", invalid="ignore"):
            w = (np.float64(Y) - d_prev) / (d_hit.astype(np.float64) - d_prev)
        w = np.clip(np.nan_to_num(w, nan=1.0), 0.0, 1.0)
        out = s_prev + w * (s_hit - s_prev)
    else:
        lo, hi = s_prev.copy(), s_hit.copy()
        # to 1e-6 voxel: the bracket is at most one segment long
        voxels = float(np.max(np.abs(rays.step[rows]).sum(axis=1))) * float(sd) if rows.size else 1.0
        for _ in range(int(np.ceil(np.log2(max(voxels, 1e-6) / 1e-6))) + 1):
            mid = 0.5 * (lo + hi)
            above = density(mid) >= Y
            hi = np.where(above, mid, hi)
            lo = np.where(above, lo, mid)
        out = 0.5 * (lo + hi)
    return np.where(at_start, s_prev, out)


def render_rays(volume, tf, origins, directions, settings=None, progress=None, cancel=None,
                threads=None, engine=None):
    """Composite arbitrary rays; returns RGBA float32, shape (N, 4), after the background.

    ``engine``: 'numpy', 'numba' (the compiled kernels of :mod:`raycast_core._numba`, when
    Numba is installed) or None / 'auto' (numba when available, else numpy).
    """
    settings = settings or Settings()
    kernel = _engine(engine, settings, volume)
    rays = _Rays(volume, origins, directions, settings)
    hits = np.flatnonzero(rays.hit)
    # neighbouring rays share cache lines of the volume: chunk in image order
    chunks = [hits[i:i + _CHUNK_RAYS] for i in range(0, hits.size, _CHUNK_RAYS)]
    return _cast(volume, tf, rays, chunks, settings, kernel, progress, cancel, threads)


def _cast(volume, tf, rays, chunks, settings, kernel, progress, cancel, threads, prepare=None):
    """Composite ``chunks`` (index arrays) of ``rays`` on threads; RGBA (N, 4) float32.

    ``prepare(chunk)``, when given, fills the chunk's rays first (in the worker thread);
    then only the chunk's hits are cast.
    """
    N = rays.n.size
    C = np.zeros((N, 3), np.float32)
    O = np.zeros(N, np.float32)
    threads = threads or min(len(chunks), os.cpu_count() or 1) or 1
    stop = threading.Event()

    skip = _occupancy(volume, tf, settings)
    exact_max = settings.method == "maximum" and settings.exact_maximum

    def work(chunk):
        if prepare is not None:
            if stop.is_set():
                raise RenderCancelled()
            prepare(chunk)
            chunk = chunk[rays.hit[chunk]]
        if kernel is not None:
            c, o, peak = kernel(volume, tf, rays, settings, chunk, skip, stop)
        else:
            m = march(volume, tf, rays, settings, chunk, cancel_event=stop, skip=skip,
                      hits=settings.shading_first)
            c, o, peak = m.C, m.O, m.value
            if settings.shading_first:
                _shade_hits(volume, rays, chunk, m.hit_s, c, settings)
        if exact_max:
            from .maxima import ray_maxima
            best = ray_maxima(volume, rays.origins[chunk], rays.directions[chunk], lower=peak,
                              compiled=kernel is not None)
            rgba = tf.premultiplied(best.astype(np.float32))
            c, o = rgba[:, :3], rgba[:, 3]
        return chunk, c, o

    # progress by samples taken, or (rays filled as they are cast) by rays
    weights = [chunk.size for chunk in chunks] if prepare is not None else \
        [int(rays.n[chunk].sum()) for chunk in chunks]
    total = max(sum(weights), 1)
    done = 0
    if progress:
        progress(0.0)
    with ThreadPoolExecutor(max_workers=threads) as pool:
        futures = [pool.submit(work, ch) for ch in chunks]
        try:
            for fut, weight in zip(futures, weights):
                chunk, c, o = fut.result()
                C[chunk] = c
                O[chunk] = o
                done += weight
                if progress:
                    progress(min(done / total, 1.0))
                if cancel is not None and cancel():
                    raise RenderCancelled()
        except BaseException:
            stop.set()
            for f in futures:
                f.cancel()
            raise
    if progress and not chunks:
        progress(1.0)
    bg = np.asarray(settings.background, np.float32)
    rgb = C + (1.0 - O)[:, None] * bg
    return np.concatenate([rgb, O[:, None]], axis=1)


def _shade_hits(volume, rays, index, hit_s, C, settings):
    """Scale first's colours ``C`` (R, 3) in place by the shading of each ray's hit."""
    from .shading import shade_factors
    hit = np.flatnonzero(np.isfinite(hit_s))
    if not hit.size:
        return
    rows = index[hit]
    u = rays.entry[rows].astype(np.float64) + hit_s[hit, None] * rays.step[rows]
    C[hit] *= shade_factors(volume, u, rays.directions[rows], settings.ambient)[:, None]


ENGINES = ("auto", "numpy", "numba")


def _engine(engine, settings, volume):
    """The compiled kernel to use, or None for the NumPy path."""
    engine = engine or os.environ.get("RAYCAST_ENGINE") or "auto"
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {', '.join(ENGINES)}; got {engine!r}")
    if engine == "numpy":
        return None
    if settings.shading_first:
        if engine == "numba":
            raise ValueError("engine='numba': first's shading renders on the NumPy path only; "
                             "use engine='numpy' or 'auto'")
        return None
    from . import _numba
    if not _numba.available():
        if engine == "numba":
            raise RuntimeError("engine='numba' needs Numba (pip install numba); "
                               "the NumPy path needs nothing")
        return None
    why = _numba.unsupported(volume)
    if why:
        if engine == "numba":
            raise ValueError(f"engine='numba': {why}; use engine='numpy' or convert the data")
        return None   # auto: the NumPy path takes every dtype
    return _numba.kernel_for(settings)


def engine_used(volume, settings=None, engine=None):
    """The engine :func:`render` takes for ``volume`` and ``settings``: 'numpy' or 'numba'.

    ``engine`` as :func:`render`'s: None or 'auto' (also ``RAYCAST_ENGINE``) is 'numba' where
    Numba is installed and its kernels read the volume's dtype, else 'numpy'.

    >>> import numpy as np
    >>> from raycast_core import Volume
    >>> engine_used(Volume(np.zeros((2, 2, 2), np.uint8)), engine="numpy")
    'numpy'
    """
    return "numpy" if _engine(engine, settings or Settings(), volume) is None else "numba"


def render(volume, tf, camera, settings=None, progress=None, cancel=None, threads=None,
           engine=None):
    """Ray cast a whole image.

    Parameters
    ----------
    volume : Volume
    tf : TransferFunction
    camera : Camera
    settings : Settings, optional
    progress : callable, optional
        Called with the fraction done, from 0.0 up to 1.0.
    cancel : callable, optional
        Polled as the work proceeds; returning True stops the render with
        :class:`RenderCancelled`.
    threads : int, optional
        Worker threads (default: one per core).
    engine : {'auto', 'numpy', 'numba'}, optional
        'auto' (default; also the environment variable ``RAYCAST_ENGINE``) uses the
        compiled Numba kernels when Numba is installed, else NumPy. Both give the same
        image to 1e-6 (every ray stops at the same sample).

    Returns
    -------
    ndarray of float32, shape (H, W, 4)
        RGB composited over the background, and alpha = O. Row 0 is the top.
    """
    settings = settings or Settings()
    s = settings.supersampling
    kernel = _engine(engine, settings, volume)
    if kernel is not None:
        # compiled: each worker makes its chunk's rays itself, so the set-up runs in parallel
        from . import _numba
        N = camera.height * camera.width * s * s
        rays = _Rays.allocate(N)
        chunks = [np.arange(i, min(i + _CHUNK_RAYS, N)) for i in range(0, N, _CHUNK_RAYS)]

        camera_rays = _numba.CameraRays(camera, s, volume, settings)

        def prepare(chunk):
            camera_rays.fill(rays, chunk[0], chunk[-1] + 1)

        rgba = _cast(volume, tf, rays, chunks, settings, kernel, progress, cancel, threads,
                     prepare)
    else:
        o, d = camera.pixel_rays(s)
        rgba = render_rays(volume, tf, o.reshape(-1, 3), d.reshape(-1, 3), settings,
                           progress=progress, cancel=cancel, threads=threads, engine="numpy")
    rgba = rgba.reshape(camera.height, camera.width, s * s, 4)
    return rgba.mean(axis=2, dtype=np.float32) if s > 1 else rgba[:, :, 0]
