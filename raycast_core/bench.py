"""Benchmarks (not tests): seconds per frame and samples per second, and load time."""

import os
import platform
import tempfile
import time

import numpy as np

from .camera import Camera
from .render import _Rays, render
from .settings import Settings
from .transfer import TransferFunction

# the thesis's Engine table with air (below 0.2) clear, as CT tables have it
BENCH_TF = [(0.0, (0, 0, 0, 0)), (0.2, (0, 0, 0, 0)), (0.556, (1, 0, 0, 0.3)), (1.0, (0, 0, 1, 0.7))]


def machine():
    """A one-line description of this machine."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return (f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, "
            f"NumPy {np.__version__}")


def sample_distance_for(volume, camera, samples_per_ray):
    """The sample distance at which rays that hit take ``samples_per_ray`` samples on average."""
    o, d = camera.pixel_rays(1)
    rays = _Rays(volume, o.reshape(-1, 3), d.reshape(-1, 3), Settings())
    return float(rays.length[rays.hit].mean() / samples_per_ray)


def speed(volume, tf, camera, methods, sample_distance, repeat=3, threads=None):
    """Rows of (method, seconds per frame, samples per frame, samples per second)."""
    o, d = camera.pixel_rays(1)
    rays = _Rays(volume, o.reshape(-1, 3), d.reshape(-1, 3), Settings(sample_distance=sample_distance))
    n_samples = int(rays.n.sum())
    rows = []
    for method in methods:
        s = Settings(method=method, sample_distance=sample_distance)
        best = np.inf
        for _ in range(repeat):
            t0 = time.perf_counter()
            render(volume, tf, camera, s, threads=threads)
            best = min(best, time.perf_counter() - t0)
        rows.append((method, best, n_samples, n_samples / best))
    return rows


def load_time(shape=(256, 256, 128), repeat=3):
    """Seconds to load a raw uint8 file of ``shape`` (x, y, z) with :func:`load_volume`."""
    from .datasets import load
    from .io import load_volume
    nx, ny, nz = shape
    data = load("ct_phantom", size=max(shape)).data[:nx, :ny, :nz]
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, f"bench_{nx}x{ny}x{nz}_uint8.raw")
        np.ascontiguousarray(data.transpose(2, 1, 0)).tofile(path)
        best = np.inf
        for _ in range(repeat):
            t0 = time.perf_counter()
            vol = load_volume(path)
            best = min(best, time.perf_counter() - t0)
        assert vol.shape == shape
    return best, nx * ny * nz


def main(args):
    from .datasets import load
    args.size = args.size or 512
    print(f"machine: {machine()}")
    print(f"date:    {time.strftime('%Y-%m-%d')}")
    t0 = time.perf_counter()
    vol = load("ct_phantom", size=args.volume_size)
    print(f"volume:  ct_phantom {'x'.join(map(str, vol.shape))} {vol.dtype} "
          f"({vol.nbytes / 1e6:.1f} MB, built in {time.perf_counter() - t0:.1f} s)")
    from .cli import DEFAULT_CAMERA_POSITION, DEFAULT_CAMERA_TARGET, DEFAULT_FOV
    cam = Camera.look_at(DEFAULT_CAMERA_POSITION, DEFAULT_CAMERA_TARGET, fov=DEFAULT_FOV,
                         width=args.size, height=args.size)
    sd = sample_distance_for(vol, cam, args.samples_per_ray)
    tf = TransferFunction(BENCH_TF)
    print(f"image:   {args.size}x{args.size}, sample distance {sd:.5f} "
          f"(~{args.samples_per_ray:g} samples per hit ray), best of {args.repeat}")
    print()
    print(f"{'method':<12}{'s/frame':>10}{'samples':>14}{'Msamples/s':>12}")
    for method, sec, n, rate in speed(vol, tf, cam, args.methods, sd, args.repeat, args.threads):
        print(f"{method:<12}{sec:>10.3f}{n:>14,d}{rate / 1e6:>12.1f}")
    sec, nbytes = load_time()
    print()
    print(f"load 256x256x128 uint8 .raw ({nbytes / 1e6:.1f} MB): {sec * 1000:.1f} ms")
    return 0
