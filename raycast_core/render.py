"""Whole-image rendering: all rays at once, in float32 chunks, on threads."""

import os
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from .compositing import method_state
from .sampling import Macrocells, _Sampler, _to_index, intersect_box, sample_count
from .settings import Settings

__all__ = ["render", "render_rays", "RenderCancelled"]

# samples per block of (rays x consecutive samples): keeps the temporaries cache-sized
_BLOCK_SAMPLES = 1 << 17
_CHUNK_RAYS = 4096


class RenderCancelled(Exception):
    """Raised by :func:`render` when its ``cancel`` callback returns True."""


class _Rays:
    """Rays in the volume's index space, with their chords and sample counts."""

    def __init__(self, volume, origins, directions, settings):
        o = np.asarray(origins, dtype=np.float64).reshape(-1, 3)
        d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
        if not (np.all(np.isfinite(o)) and np.all(np.isfinite(d))):
            raise ValueError("ray origins and directions must be finite")
        norm = np.linalg.norm(d, axis=1, keepdims=True)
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


def _occupancy(volume, tf, settings):
    """Per macrocell: can a sample there change C or O? None when nothing is skipped."""
    if settings.method not in ("accumulate", "first"):
        return None  # average and maximum need every density
    cells = Macrocells.of(volume)
    eps = np.float32(1e-5)  # float32 trilinear may step an ulp outside the voxel range
    if settings.method == "accumulate":
        occupied = tf.max_opacity_between(cells.min - eps, cells.max + eps) > 0
    else:
        occupied = cells.max >= np.float32(settings.density_matching_value) - eps
    if occupied.all():
        return None
    return cells, occupied.ravel()


def _occupied_span(skip, rays, rows, sd, n):
    """Per ray, the range of sample indices inside the box around all occupied macrocells.

    Samples outside it lie in empty macrocells, so skipping them changes nothing.
    """
    cells, occupied = skip
    occ = occupied.reshape(cells.shape)
    k_next = np.zeros(rows.size, np.int64)
    k_stop = n.copy()
    if not occ.any():
        return k_stop, k_stop  # nothing to sample at all
    lo = np.array([np.flatnonzero(occ.any(axis=tuple(b for b in range(3) if b != a))).min()
                   for a in range(3)], np.float64) * cells.size
    hi = np.array([np.flatnonzero(occ.any(axis=tuple(b for b in range(3) if b != a))).max() + 1
                   for a in range(3)], np.float64) * cells.size
    e = rays.entry[rows].astype(np.float64)
    d = rays.step[rows].astype(np.float64)
    # from the entry point: s in [s_in, s_out] is inside the occupied box
    s_in, s_out, hit = intersect_box(e, d, lo - 1e-3, hi + 1e-3)
    k_next = np.where(hit, np.floor(s_in / float(sd)) - 1, k_stop).astype(np.int64)
    np.maximum(k_next, 0, out=k_next)
    k_end = np.where(hit, np.ceil(s_out / float(sd)) + 1, 0).astype(np.int64)
    return k_next, np.minimum(k_stop, k_end)


def march(volume, tf, rays, settings, index, record=False, cancel_event=None, skip=None):
    """Sample and composite rays ``index`` of ``rays``.

    Returns ``(C (R, 3), O (R,), termination (R,), records)``; records is a list
    (one per ray) of per-block dicts when ``record`` is True, else None.
    Finished rays leave the working set (their C and O are frozen, so the image
    is the same); with ``record`` and early ray termination off, terminated rays
    keep sampling so their later samples can be shown. ``skip``, from
    :func:`_occupancy`, lets blocks of samples in empty macrocells go unsampled
    (they have zero opacity, so C and O are exactly unchanged).
    """
    index = np.asarray(index)
    R = index.size
    C_out = np.zeros((R, 3), np.float32)
    O_out = np.zeros(R, np.float32)
    term_out = np.full(R, -1, np.int64)
    sampler = _Sampler.of(volume)
    n_all = rays.n[index]
    active = np.flatnonzero(n_all > 0)
    state = method_state(active.size, settings, tf)
    keep_sampling = record and not settings.early_ray_termination
    frozen = np.zeros(active.size, bool)  # terminated but still sampled (record only)
    blocks = [[] for _ in range(R)] if record else None
    sd = np.float32(settings.sample_distance)
    accumulate = settings.method == "accumulate"
    # per ray: the next sample to take, and one past the last one that can matter
    k_next = np.zeros(active.size, np.int64)
    k_stop = n_all[active].copy()
    if skip is not None:
        k_next, k_stop = _occupied_span(skip, rays, index[active], sd, k_stop)
        alive = k_next < k_stop
        if not accumulate:
            # first: a ray that meets no occupied macrocell never matches, giving f(0)
            C, O = method_state(1, settings, tf).final()
            C_out[active[~alive]] = C[0]
            O_out[active[~alive]] = O[0]
        active, k_next, k_stop = active[alive], k_next[alive], k_stop[alive]
        state.compact(alive)
        frozen = frozen[alive]
    while active.size:
        if cancel_event is not None and cancel_event.is_set():
            raise RenderCancelled()
        B = int(np.clip(_BLOCK_SAMPLES // active.size, 8, 1024 if record else 32))
        rows = index[active]
        n = rays.n[rows]
        k = k_next[:, None] + np.arange(B)
        s = (k + 0.5).astype(np.float32)
        s *= sd
        ends = n - 1 - k_next  # block column of each ray's last sample
        lengths = np.full((rows.size, B), sd, np.float32)
        valid = k < k_stop[:, None]
        if np.any(ends < B):  # some rays end here: a shorter last segment
            m = np.flatnonzero(ends < B)
            last_start = (n[m] - 1) * float(sd)
            last_len = rays.length[rows[m]] - last_start
            s[m, ends[m]] = last_start + 0.5 * last_len
            lengths[m, ends[m]] = last_len
        lengths[~valid] = 0.0
        u = [rays.entry[rows, a][:, None] + s * rays.step[rows, a][:, None] for a in range(3)]
        j = np.full(rows.size, -1, np.int64)
        rec = None
        if skip is None:
            d = sampler.at(*u)
            j, rec = state.step(d, lengths, valid, record)
        else:
            # only samples in occupied macrocells are taken; the rest have zero opacity
            cells, occupied = skip
            hot = occupied.take(cells.index(*u))
            hot &= valid
            busy = np.flatnonzero(hot.any(axis=1))
            if busy.size:
                if busy.size < rows.size:
                    hot = hot[busy]
                    u = [c[busy] for c in u]
                    lengths_b = lengths[busy]
                else:
                    lengths_b = lengths
                d = np.zeros(hot.shape, np.float32)
                d[hot] = sampler.at(u[0][hot], u[1][hot], u[2][hot])
                j_b, _ = state.step_rows(busy if busy.size < rows.size else slice(None),
                                         d, lengths_b, hot, False)
                j[busy] = j_b
        newly = (j >= 0) & ~frozen
        if record:
            for i, a in enumerate(active):
                nv = int(valid[i].sum())
                blocks[a].append({"t": rays.t_in[rows[i]] + s[i, :nv].astype(np.float64),
                                  "lengths": lengths[i, :nv].astype(np.float64),
                                  "densities": d[i, :nv],
                                  **{k: v[i, :nv] for k, v in rec.items()}})
        if np.any(newly):
            term_out[active[newly]] = k_next[newly] + j[newly]
            if accumulate:
                C, O = state.final()
                C_out[active[newly]] = C[newly]
                O_out[active[newly]] = O[newly]
        finished = k_stop <= k_next + B
        if keep_sampling:
            frozen |= newly
            done = finished
        else:
            done = finished | newly
        if np.any(done):
            C, O = state.final()
            # accumulate's C and O were stored at termination; the others hold their value
            fin = done & ~(newly | frozen) if accumulate else done
            C_out[active[fin]] = C[fin]
            O_out[active[fin]] = O[fin]
            keep = ~done
            active = active[keep]
            frozen = frozen[keep]
            k_next = k_next[keep]
            k_stop = k_stop[keep]
            state.compact(keep)
        k_next = k_next + B
    return C_out, O_out, term_out, blocks


def render_rays(volume, tf, origins, directions, settings=None, progress=None, cancel=None,
                threads=None):
    """Composite arbitrary rays; returns RGBA float32, shape (N, 4), after the background."""
    settings = settings or Settings()
    rays = _Rays(volume, origins, directions, settings)
    N = rays.n.size
    C = np.zeros((N, 3), np.float32)
    O = np.zeros(N, np.float32)
    hits = np.flatnonzero(rays.hit)
    # neighbouring rays share cache lines of the volume: chunk in image order
    chunks = [hits[i:i + _CHUNK_RAYS] for i in range(0, hits.size, _CHUNK_RAYS)]
    threads = threads or min(len(chunks), os.cpu_count() or 1) or 1
    stop = threading.Event()

    skip = _occupancy(volume, tf, settings)

    def work(chunk):
        c, o, _, _ = march(volume, tf, rays, settings, chunk, cancel_event=stop, skip=skip)
        return chunk, c, o

    total = max(int(rays.n[hits].sum()), 1)
    done_samples = 0
    if progress:
        progress(0.0)
    with ThreadPoolExecutor(max_workers=threads) as pool:
        futures = [pool.submit(work, ch) for ch in chunks]
        try:
            for fut in futures:
                chunk, c, o = fut.result()
                C[chunk] = c
                O[chunk] = o
                done_samples += int(rays.n[chunk].sum())
                if progress:
                    progress(min(done_samples / total, 1.0))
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


def render(volume, tf, camera, settings=None, progress=None, cancel=None, threads=None):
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

    Returns
    -------
    ndarray of float32, shape (H, W, 4)
        RGB composited over the background, and alpha = O. Row 0 is the top.
    """
    settings = settings or Settings()
    s = settings.supersampling
    o, d = camera.pixel_rays(s)
    rgba = render_rays(volume, tf, o.reshape(-1, 3), d.reshape(-1, 3), settings,
                       progress=progress, cancel=cancel, threads=threads)
    rgba = rgba.reshape(camera.height, camera.width, s * s, 4)
    return rgba.mean(axis=2, dtype=np.float32) if s > 1 else rgba[:, :, 0]
