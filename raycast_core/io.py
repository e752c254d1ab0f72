"""Reading and writing volumes: raw (``.raw``, ``.raw.gz``), NumPy ``.npy`` and OpenVDB ``.vdb``.

Raw files store x fastest, then y, then z. They are read into one buffer and
viewed as ``[x, y, z]`` (``reshape(nz, ny, nx).transpose(2, 1, 0)``): no copy,
and the stored dtype is kept (a 256x256x128 uint8 scan takes 8 MiB).

What a raw file holds (dims, dtype, byte order, spacing, value range) comes, in
order of precedence, from the arguments, a JSON *sidecar* next to the file, and
the file name (``engine_256x256x128_uint8.raw.gz``). A sidecar is a JSON object
with the keys ``dims_xyz``, ``dtype``, ``spacing_xyz``, ``value_range``,
``endianness`` (``"little"``/``"big"``) and ``files`` (the file names it
describes); it is found as ``<file>.json``, ``<stem>.json``, or any ``*.json``
in the same directory whose ``files`` lists the file. Its ``value_range``
describes the data (its min and max) and is used for non-uint8 data only: uint8
data is divided by 255 (design.md). The sidecars :func:`save_volume` writes also
carry ``density_range``, the stored values mapped to densities 0 and 1, which
is always used.
"""

import gzip
import json
import os
import re
import sys
import zlib
from pathlib import Path

import numpy as np

from ._openvdb import import_openvdb
from .volume import Volume

__all__ = ["LoadCancelled", "load_volume", "save_volume", "read_vdb", "save_vdb", "vdb_index_to_grid",
           "parse_raw_name", "find_sidecar"]

_DTYPE_NAMES = ("uint8", "int8", "uint16", "int16", "uint32", "int32", "uint64", "int64",
                "float16", "float32", "float64")
_DTYPE_ALIASES = {"float": "float32", "double": "float64", "ubyte": "uint8",
                  "ushort": "uint16", "short": "int16"}
_DIMS_RE = re.compile(r"(?<![0-9])([0-9]+)x([0-9]+)x([0-9]+)(?![0-9x])", re.IGNORECASE)
_DTYPE_RE = re.compile(r"(?<![a-z0-9])(u?int(?:8|16|32|64)|float(?:16|32|64)?|double)(?![a-z0-9])",
                       re.IGNORECASE)
_SUFFIXES = (".raw.gz", ".raw", ".npy", ".vdb", ".json")
_SIDECAR_MAX_BYTES = 1 << 20
_CHUNK = 1 << 18
_RAW_CHUNK = 1 << 22  # progress and cancel are checked every 4 MiB
_SIDECAR_KEYS = frozenset({"dims_xyz", "dtype", "spacing_xyz", "value_range", "density_range",
                           "endianness", "files"})

#: OpenVDB grid value types read as scalars, and the NumPy dtype they are copied into.
_VDB_SCALARS = {"float": np.float32, "double": np.float64, "int32": np.int32,
                "int64": np.int64, "bool": np.bool_}


# -- names, sidecars, arguments ------------------------------------------------------------
def _kind(path):
    lower = path.name.lower()
    for suffix in _SUFFIXES:
        if lower.endswith(suffix):
            return suffix
    raise ValueError(f"{path}: unknown volume file type; supported: "
                     ".raw, .raw.gz, .npy, .vdb (or a .json sidecar naming a raw file)")


def _stem(name):
    lower = name.lower()
    for suffix in _SUFFIXES:
        if lower.endswith(suffix):
            return name[: -len(suffix)]
    return Path(name).stem


def parse_raw_name(filename):
    """Read dims and dtype from a raw file's name.

    Parameters
    ----------
    filename : str or path-like
        A name such as ``engine_256x256x128_uint8.raw.gz`` or ``bucky32x32x32.raw``.

    Returns
    -------
    dict
        ``name`` (the name without dims, dtype and suffix), ``dims`` (a tuple
        ``(nx, ny, nz)`` or None) and ``dtype`` (a NumPy dtype name or None).

    Examples
    --------
    >>> parse_raw_name("engine_256x256x128_uint8.raw.gz")
    {'name': 'engine', 'dims': (256, 256, 128), 'dtype': 'uint8'}
    >>> parse_raw_name("bucky32x32x32.raw")
    {'name': 'bucky', 'dims': (32, 32, 32), 'dtype': None}
    """
    stem = _stem(Path(filename).name)
    spans = []
    dims = dtype = None
    found = list(_DIMS_RE.finditer(stem))
    if found:
        m = found[-1]
        dims = tuple(int(v) for v in m.groups())
        spans.append(m.span())
    found = list(_DTYPE_RE.finditer(stem))
    if found:
        m = found[-1]
        token = m.group(1).lower()
        dtype = _DTYPE_ALIASES.get(token, token)
        spans.append(m.span())
    name = stem
    for a, b in sorted(spans, reverse=True):
        name = name[:a] + " " + name[b:]
    name = re.sub(r"[\s_.\-]+", "_", name).strip("_") or stem
    return {"name": name, "dims": dims, "dtype": dtype}


def _read_json(path):
    with open(path, "r", encoding="utf-8") as f:
        return json.load(f)


def find_sidecar(path):
    """Find and read the JSON sidecar describing a volume file.

    Parameters
    ----------
    path : str or path-like
        The volume file.

    Returns
    -------
    (Path, dict) or None
        The sidecar's path and contents, or None when there is none. Looked for,
        in order: ``<file>.json``, ``<stem>.json`` and any ``*.json`` in the same
        directory whose ``files`` list holds the file's name.

    Raises
    ------
    ValueError
        If ``<file>.json`` exists but is not a JSON object with sidecar keys
        (a ``<stem>.json`` that is not a sidecar, e.g. a transfer function, is skipped).
    """
    path = Path(path)
    folder = path.parent
    named = [folder / (path.name + ".json"), folder / (_stem(path.name) + ".json")]
    for strict, cand in zip((True, False), named):
        if not cand.is_file() or cand == path:
            continue
        try:
            meta = _read_json(cand)
        except (OSError, ValueError) as e:
            if strict:
                raise ValueError(f"{cand}: sidecar of {path.name} is not valid JSON ({e})") from e
            continue
        if not isinstance(meta, dict) or not _SIDECAR_KEYS.intersection(meta):
            if strict:
                raise ValueError(f"{cand}: sidecar of {path.name} must be a JSON object with "
                                 f"some of the keys {sorted(_SIDECAR_KEYS)}")
            continue  # e.g. a transfer function saved next to the volume
        files = meta.get("files")
        if not files or path.name in files:
            return cand, meta
    try:
        others = sorted(folder.glob("*.json"))
    except OSError:
        return None
    for cand in others:
        if cand in named or cand == path:
            continue
        try:
            if cand.stat().st_size > _SIDECAR_MAX_BYTES:
                continue
            meta = _read_json(cand)
        except (OSError, ValueError):
            continue
        if isinstance(meta, dict) and path.name in (meta.get("files") or ()):
            return cand, meta
    return None


def _dtype(value, what):
    if isinstance(value, str):
        value = _DTYPE_ALIASES.get(value.strip().lower(), value.strip())
    try:
        dt = np.dtype(value)
    except TypeError as e:
        raise ValueError(f"{what}: unknown dtype {value!r}; use one of {', '.join(_DTYPE_NAMES)}") from e
    if dt.kind not in "uif":
        raise ValueError(f"{what}: dtype must be an integer or float type; got {dt}")
    return dt


def _byte_order(value, what):
    """'<', '>' or None from 'little', 'big', '<', '>', '=', 'native' or None."""
    if value is None:
        return None
    v = str(value).strip().lower()
    if v in ("<", "little", "little-endian", "le"):
        return "<"
    if v in (">", "big", "big-endian", "be"):
        return ">"
    if v in ("=", "native"):
        return "<" if sys.byteorder == "little" else ">"
    raise ValueError(f"{what}: byte_order must be 'little', 'big', '<', '>' or 'native'; "
                     f"got {value!r}")


def _sidecar_byte_order(value):
    v = str(value or "").strip().lower()
    if v.startswith("little"):
        return "<"
    if v.startswith("big"):
        return ">"
    return None


def _dims(value, what):
    try:
        dims = tuple(int(v) for v in value)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{what}: dims must be three positive integers (nx, ny, nz); "
                         f"got {value!r}") from e
    if len(dims) != 3 or min(dims) <= 0 or any(float(a) != float(b) for a, b in zip(dims, value)):
        raise ValueError(f"{what}: dims must be three positive integers (nx, ny, nz); got {value!r}")
    return dims


def _existing(path):
    path = Path(os.fspath(path)).expanduser()
    if not path.exists():
        raise FileNotFoundError(f"volume file not found: {path}")
    if path.is_dir():
        raise IsADirectoryError(f"expected a volume file, got a directory: {path}")
    return path


def _make_volume(path, data, spacing, value_range, name):
    try:
        return Volume(data, spacing=spacing, value_range=value_range, name=name)
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from e


# -- loading --------------------------------------------------------------------------------
class LoadCancelled(Exception):
    """Raised by :func:`load_volume` when its ``cancel`` callback returns True."""


def _reporter(progress, cancel):
    """One callable for the readers: report a fraction, then stop if cancelled."""
    def report(fraction):
        if progress is not None:
            progress(min(max(float(fraction), 0.0), 1.0))
        if cancel is not None and cancel():
            raise LoadCancelled("loading was cancelled")
    return report


def load_volume(path, dims=None, dtype=None, spacing=None, byte_order=None, value_range=None,
                grid=None, progress=None, cancel=None):
    """Load a volume from a ``.raw``, ``.raw.gz``, ``.npy`` or ``.vdb`` file.

    Parameters
    ----------
    path : str or path-like
        The file. A ``.json`` sidecar may be given instead of the raw file it describes.
    dims : sequence of 3 ints, optional
        ``(nx, ny, nz)`` of a raw file. Default: from the sidecar, else the file name.
    dtype : str or numpy.dtype, optional
        Stored type of a raw file (``uint8``, ``int16``, ``uint16``, ``float32``,
        ``float64``, ...). Default: from the sidecar, else the file name.
    spacing : sequence of 3 floats, optional
        Voxel size along x, y, z. Default: the sidecar's ``spacing_xyz`` (raw,
        npy), the grid's voxel size (vdb), else ``(1, 1, 1)``.
    byte_order : {'little', 'big', '<', '>', 'native'}, optional
        Byte order of a raw file. Default: the sidecar's ``endianness``, else
        little-endian. Data read is always returned in native byte order.
    value_range : (float, float), optional
        Stored values mapped to densities 0 and 1. Default: as described in the
        module docstring, else :class:`Volume`'s rule (uint8 / 255, others by min and max).
    grid : str, optional
        Name of the grid to read from a ``.vdb`` file. Default: the float grid named
        ``"density"``, else the first float grid (see :func:`read_vdb`).
    progress : callable, optional
        Called with the fraction read, 0.0 up to 1.0 (raw and raw.gz files report
        as they read, in chunks; other files at start and end).
    cancel : callable, optional
        Polled between chunks; returning True stops with :class:`LoadCancelled`
        and nothing is returned.

    Returns
    -------
    Volume
        ``data`` of shape ``(nx, ny, nz)`` indexed ``[x, y, z]`` in the stored dtype.

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    ValueError
        If the file's size does not match dims and dtype, dims or dtype cannot be
        determined, a ``.npy`` file holds pickled objects, the data holds NaN or
        infinite values, ... The message names the file.
    ImportError
        For ``.vdb`` when no OpenVDB Python bindings are available.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     p = Path(d) / "tiny_2x1x1_uint8.raw"
    ...     _ = p.write_bytes(bytes([10, 20]))
    ...     load_volume(p).data[:, 0, 0].tolist()
    [10, 20]
    """
    path = _existing(path)
    kind = _kind(path)
    report = _reporter(progress, cancel)
    if kind == ".json":
        meta = _read_json(path)
        files = meta.get("files") if isinstance(meta, dict) else None
        if not files:
            raise ValueError(f"{path}: sidecar has no 'files' entry naming the raw file")
        return load_volume(path.parent / files[0], dims, dtype, spacing, byte_order,
                           value_range, grid, progress, cancel)
    report(0.0)
    if kind == ".vdb":
        _raw_only(path, dims=dims, dtype=dtype, byte_order=byte_order)
        vol = read_vdb(path, grid=grid, spacing=spacing, value_range=value_range)
        report(1.0)
        return vol
    if grid is not None:
        raise ValueError(f"{path}: grid= applies to .vdb files only")
    side = find_sidecar(path)
    meta = side[1] if side else {}
    if kind == ".npy":
        _raw_only(path, dtype=dtype, byte_order=byte_order)
        data = _load_npy(path, report)
        if dims is not None and tuple(data.shape) != _dims(dims, str(path)):
            raise ValueError(f"{path}: array has shape {data.shape}, not the dims {tuple(dims)} given")
        name = meta.get("name") or _stem(path.name)
    else:
        parsed = parse_raw_name(path.name)
        dims = _resolve_dims(path, dims, meta, parsed)
        dt = _resolve_dtype(path, dtype, meta, parsed)
        order = _byte_order(byte_order, str(path))
        if order is None and dt.byteorder in "<>":
            order = dt.byteorder
        if order is None:
            order = _sidecar_byte_order(meta.get("endianness")) or "<"
        data = _read_raw(path, dims, dt.newbyteorder(order), gz=(kind == ".raw.gz"),
                         report=report)
        name = meta.get("name") or parsed["name"]
    if spacing is None:
        spacing = meta.get("spacing_xyz", (1.0, 1.0, 1.0))
    if value_range is None:
        if meta.get("density_range") is not None:
            value_range = meta["density_range"]
        elif meta.get("value_range") is not None and data.dtype != np.uint8:
            value_range = meta["value_range"]
    vol = _make_volume(path, data, spacing, value_range, name)
    report(1.0)
    return vol


def _raw_only(path, **given):
    bad = [k for k, v in given.items() if v is not None]
    if bad:
        raise ValueError(f"{path}: {', '.join(bad)} appl{'ies' if len(bad) == 1 else 'y'} "
                         f"to raw files only")


def _how_to(path):
    return (f"pass dims=(nx, ny, nz) and dtype (e.g. 'uint8', 'int16', 'float32'), name the file "
            f"like 'engine_256x256x128_uint8.raw', or put a JSON sidecar with 'dims_xyz' and "
            f"'dtype' next to it ({path.name}.json)")


def _resolve_dims(path, dims, meta, parsed):
    if dims is not None:
        return _dims(dims, str(path))
    if meta.get("dims_xyz") is not None:
        return _dims(meta["dims_xyz"], f"{path} (sidecar dims_xyz)")
    if parsed["dims"] is not None:
        return _dims(parsed["dims"], str(path))
    raise ValueError(f"{path}: cannot tell the dimensions of this raw file; {_how_to(path)}")


def _resolve_dtype(path, dtype, meta, parsed):
    if dtype is not None:
        return _dtype(dtype, str(path))
    if meta.get("dtype") is not None:
        return _dtype(meta["dtype"], f"{path} (sidecar dtype)")
    if parsed["dtype"] is not None:
        return _dtype(parsed["dtype"], str(path))
    raise ValueError(f"{path}: cannot tell the data type of this raw file; {_how_to(path)}")


def _size_error(path, actual, dims, dt, what="file holds"):
    nx, ny, nz = dims
    need = nx * ny * nz * dt.itemsize
    return ValueError(f"{path}: {what} {actual} bytes, but {nx}x{ny}x{nz} voxels of "
                      f"{dt.name} ({dt.itemsize} byte(s) each) need {need} bytes; "
                      f"check dims and dtype")


def _read_raw(path, dims, dt, gz, report=None):
    nx, ny, nz = dims
    count = nx * ny * nz
    need = count * dt.itemsize
    if gz:
        flat = np.frombuffer(_gunzip_exact(path, need, dims, dt, report), dtype=dt)
    else:
        size = path.stat().st_size
        if size != need:
            raise _size_error(path, size, dims, dt)
        flat = np.empty(count, dtype=dt)
        with open(path, "rb") as f:
            got = _read_into(f, flat, report)
        if got != need:  # the file shrank under us
            raise _size_error(path, got, dims, dt)
    if not flat.dtype.isnative:
        flat = flat.byteswap().view(flat.dtype.newbyteorder("="))
    return flat.reshape(nz, ny, nx).transpose(2, 1, 0)


def _read_into(f, flat, report=None):
    """Fill ``flat`` from file ``f`` in chunks, so progress is reported and cancel heard;
    returns the bytes read (fewer than ``flat.nbytes``: the file ended early)."""
    need = flat.nbytes
    view = memoryview(flat.view(np.uint8))
    got = 0
    try:
        while got < need:
            n = f.readinto(view[got:got + _RAW_CHUNK])
            if not n:
                break
            got += n
            if report is not None:
                report(got / need)
    finally:
        view.release()
    return got


def _read_npy_chunks(path, report):
    """The array of a plain version 1 or 2 .npy of a numeric dtype, or None (not one)."""
    fmt = np.lib.format
    try:
        with open(path, "rb") as f:
            version = fmt.read_magic(f)
            if version == (1, 0):
                shape, fortran, dt = fmt.read_array_header_1_0(f)
            elif version == (2, 0):
                shape, fortran, dt = fmt.read_array_header_2_0(f)
            else:
                return None
            if dt.hasobject:
                return None
            flat = np.empty(int(np.prod(shape, dtype=np.int64)), dtype=dt)
            got = _read_into(f, flat, report)
    except (OSError, ValueError, EOFError):
        return None
    if got != flat.nbytes:
        return None      # truncated: np.load says so
    return flat.reshape(shape[::-1]).T if fortran else flat.reshape(shape)


def _gunzip_exact(path, need, dims, dt, report=None):
    """Decompress into one bytearray of ``need`` bytes (no second copy)."""
    buf = bytearray(need)
    view = memoryview(buf)
    got = extra = 0
    try:
        with gzip.open(path, "rb") as f:
            while got < need:  # in chunks: GzipFile.readinto allocates a temporary as big
                n = f.readinto(view[got:got + _CHUNK])
                if not n:
                    break
                got += n
                if report is not None and got % _RAW_CHUNK < _CHUNK:
                    report(got / need)
            if got == need:
                while True:
                    chunk = f.read(_CHUNK)
                    if not chunk:
                        break
                    extra += len(chunk)
    except (OSError, EOFError, zlib.error) as e:
        raise ValueError(f"{path}: not a readable gzip file ({e})") from e
    finally:
        view.release()
    if got + extra != need:
        raise _size_error(path, got + extra, dims, dt, what="decompressed data holds")
    return buf


def _load_npy(path, report=None):
    """The array of a .npy file, read in chunks (progress, cancel) like a raw file; other
    cases (an .npz, a version-3 header, errors) go through ``np.load`` for its messages."""
    data = _read_npy_chunks(path, report)
    if data is not None:
        return data
    try:
        data = np.load(path, allow_pickle=False, mmap_mode=None)
    except ValueError as e:
        if "pickle" in str(e).lower():
            raise ValueError(f"{path}: holds pickled Python objects (an object array or a "
                             "pickle); refusing to load it, since unpickling a data file can "
                             "run code. Save a numeric array with numpy.save instead") from e
        raise ValueError(f"{path}: not a readable .npy file ({e})") from e
    except (OSError, EOFError) as e:
        raise ValueError(f"{path}: not a readable .npy file ({e})") from e
    if not isinstance(data, np.ndarray):
        if hasattr(data, "close"):
            data.close()
        raise ValueError(f"{path}: is an .npz archive, not a single .npy array")
    return data


# -- saving ---------------------------------------------------------------------------------
def save_volume(volume, path, sidecar=True):
    """Write a volume to ``.npy``, ``.raw``, ``.raw.gz`` or ``.vdb``.

    Parameters
    ----------
    volume : Volume or ndarray, shape (nx, ny, nz)
        The volume (an array is wrapped in a :class:`Volume`).
    path : str or path-like
        Target file; its suffix picks the format. ``.vdb`` is written by
        :func:`save_vdb` with its defaults (float32 densities, grid "density").
    sidecar : bool, optional
        For ``.npy`` and raw files, also write ``<file>.json`` with dims, dtype,
        byte order, spacing and the density range, so that :func:`load_volume`
        restores the same volume. Default True.

    Returns
    -------
    pathlib.Path
        The path written. Raw files are little-endian, x fastest, then y, then z.
    """
    if not isinstance(volume, Volume):
        volume = Volume(volume)
    path = Path(os.fspath(path)).expanduser()
    kind = _kind(path)
    if kind == ".vdb":
        return save_vdb(volume, path)
    if kind == ".json":
        raise ValueError(f"{path}: a sidecar is written next to a .raw or .npy file, not alone")
    data = volume.data
    if kind == ".npy":
        with open(path, "wb") as f:
            np.save(f, data, allow_pickle=False)
    else:
        zyx = data.transpose(2, 1, 0)  # C order of [z][y][x] is x fastest
        zyx = np.ascontiguousarray(zyx, dtype=data.dtype.newbyteorder("<"))
        if kind == ".raw.gz":
            with gzip.open(path, "wb", compresslevel=6) as f:
                f.write(memoryview(zyx).cast("B"))
        else:
            zyx.tofile(path)
    if sidecar:
        _write_sidecar(volume, path)
    return path


def _write_sidecar(volume, path):
    data = volume.data
    lo, hi = volume.value_range
    meta = {
        "name": volume.name or parse_raw_name(path.name)["name"],
        "dims_xyz": list(volume.shape),
        "dtype": data.dtype.name,
        "endianness": "little" if data.dtype.itemsize > 1 else "n/a (1 byte)",
        "memory_order": "x fastest, then y, then z" if _kind(path) != ".npy"
                        else "npy array indexed [x, y, z]",
        "spacing_xyz": [float(s) for s in volume.spacing],
        "value_range": [float(data.min()), float(data.max())],
        "raw_bytes": int(data.nbytes),
        "files": [path.name],
    }
    if hi > lo:
        meta["density_range"] = [float(lo), float(hi)]
    with open(path.parent / (path.name + ".json"), "w", encoding="utf-8") as f:
        json.dump(meta, f, indent=2)


# -- OpenVDB --------------------------------------------------------------------------------
def vdb_index_to_grid(volume):
    """The index-to-grid-frame transform :func:`save_vdb` writes.

    OpenVDB puts voxel ``(i, j, k)``'s value at index point ``(i, j, k)``; this
    map sends it to the grid-frame centre of cell ``(i, j, k)``:
    ``p = (ijk + 0.5) * s - h``, with ``h`` = :attr:`Volume.half_extent` and
    ``s = 2 h / n`` the voxel size in the grid frame.

    Parameters
    ----------
    volume : Volume

    Returns
    -------
    ndarray, shape (4, 4)
        Column-vector convention: ``p = M @ [i, j, k, 1]``. (OpenVDB's Python
        ``createLinearTransform`` takes the transpose, translation in the last row.)

    Examples
    --------
    >>> vol = Volume(np.zeros((4, 2, 2), np.uint8))
    >>> vdb_index_to_grid(vol).round(3).tolist()
    [[0.5, 0.0, 0.0, -0.75], [0.0, 0.5, 0.0, -0.25], [0.0, 0.0, 0.5, -0.25], [0.0, 0.0, 0.0, 1.0]]
    """
    n = np.asarray(volume.shape, dtype=np.float64)
    h = volume.half_extent
    s = 2.0 * h / n
    m = np.eye(4)
    m[:3, :3] = np.diag(s)
    m[:3, 3] = -h + 0.5 * s
    return m


def save_vdb(volume, path, grid_name="density", density=True):
    """Write a volume as one float grid of an OpenVDB file.

    The grid's transform maps OpenVDB index space to the volume's *grid frame*
    (the box centred on the origin, longest side 2.0): voxel ``(i, j, k)`` sits
    at ``((i, j, k) + 0.5) * s - h`` (see :func:`vdb_index_to_grid`), so its
    cell ``[i-0.5, i+0.5]`` in index space is the grid-frame cell of voxel
    ``(i, j, k)`` and the voxels exactly fill the box ``[-h, h]``. Blender
    (4.x/5.x) treats a VDB voxel the same way (its texture spans index
    ``[min - 0.5, max + 0.5]``), so a Blender Volume object made from this file,
    given the grid box object's ``matrix_world`` (``Volume.matrix``), lines up
    with the box. ``Volume.matrix`` itself is not written.

    Voxels equal to 0 are inactive (the grid's background is 0). The grid's
    string metadata ``"raycast"`` (JSON) records ``dims``, ``spacing``,
    ``value_range``, ``density``, ``name`` and ``index_to_grid`` so that
    :func:`read_vdb` restores the full box.

    Parameters
    ----------
    volume : Volume
    path : str or path-like
        The ``.vdb`` file to write.
    grid_name : str, optional
        Grid name; Blender looks for ``"density"``. Default ``"density"``.
    density : bool, optional
        True (default): write the densities in [0, 1] as float32. False: write
        the stored values (float64 data as a double grid, else float32).

    Returns
    -------
    pathlib.Path

    Raises
    ------
    ImportError
        If no OpenVDB Python bindings are available.
    """
    vdb = import_openvdb()
    path = Path(os.fspath(path)).expanduser()
    data = np.ascontiguousarray(volume.data)  # copyFromArray ignores strides: C order [x, y, z]
    if density:
        values = volume.densities(data)
        value_range = (0.0, 1.0)
        grid = vdb.FloatGrid()
    else:
        if data.dtype == np.float64:
            values, grid = data, vdb.DoubleGrid()
        else:
            values, grid = np.ascontiguousarray(data, dtype=np.float32), vdb.FloatGrid()
        value_range = volume.value_range
    grid.copyFromArray(values)
    grid.name = str(grid_name)
    grid.gridClass = vdb.GridClass.FOG_VOLUME
    m = vdb_index_to_grid(volume)
    grid.transform = vdb.createLinearTransform(m.T.tolist())
    grid["raycast"] = json.dumps({
        "dims": list(volume.shape), "spacing": [float(s) for s in volume.spacing],
        "value_range": [float(v) for v in value_range], "density": bool(density),
        "name": volume.name, "index_to_grid": m.tolist()})
    vdb.write(str(path), [grid])
    return path


def read_vdb(path, grid=None, spacing=None, value_range=None, use_file_transform=False):
    """Read one scalar grid of an OpenVDB file into a :class:`Volume`.

    The dense region copied is the box recorded by :func:`save_vdb` (its
    ``"raycast"`` metadata), else the grid's active-voxel bounding box.

    Parameters
    ----------
    path : str or path-like
    grid : str, optional
        Grid name. Default: the float (or double) grid named ``"density"`` if there is
        one, else the first float grid as the bindings list them (OpenVDB 12's Python
        bindings list grids sorted by name, not in file order).
    spacing : sequence of 3 floats, optional
        Default: the spacing recorded by :func:`save_vdb`, else the voxel size.
    value_range : (float, float), optional
        Default: the range recorded by :func:`save_vdb` ((0, 1) for densities),
        else :class:`Volume`'s min/max rule.
    use_file_transform : bool, optional
        If True, set ``Volume.matrix`` to the file's placement (``file_matrix``
        below) instead of the identity.

    Returns
    -------
    Volume
        ``data`` indexed ``[x, y, z]`` (float32 for float grids). The volume also
        gets an attribute ``file_matrix`` (ndarray, shape (4, 4)): grid frame to
        the file's world space. It is the identity for files from :func:`save_vdb`.
    """
    vdb = import_openvdb()
    path = _existing(path)
    try:
        metas = vdb.readAllGridMetadata(str(path))
    except Exception as e:
        raise ValueError(f"{path}: not a readable OpenVDB file ({e})") from e
    listing = ", ".join(f"{g.name!r} ({g.valueTypeName})" for g in metas) or "none"
    if grid is None:
        floats = [g for g in metas if g.valueTypeName in ("float", "double")]
        if not floats:
            raise ValueError(f"{path}: no float grid in this file (grids: {listing}); "
                             "pass grid=<name>")
        # the bindings list grids by name, not in file order: prefer Blender's "density"
        meta = next((g for g in floats if g.name == "density"), floats[0])
    else:
        named = [g for g in metas if g.name == grid]
        if not named:
            raise ValueError(f"{path}: no grid named {grid!r} (grids: {listing})")
        meta = named[0]
    if meta.valueTypeName not in _VDB_SCALARS:
        raise ValueError(f"{path}: grid {meta.name!r} holds {meta.valueTypeName} values; "
                         f"only scalar grids ({', '.join(_VDB_SCALARS)}) can be read")
    g = vdb.read(str(path), meta.name)
    info = _raycast_meta(g)
    dims = info.get("dims")
    if dims is not None:
        lo = np.zeros(3, dtype=np.int64)
        shape = _dims(dims, f"{path} (raycast metadata)")
    else:
        if g.activeVoxelCount() == 0:
            raise ValueError(f"{path}: grid {meta.name!r} has no active voxels")
        bmin, bmax = g.evalActiveVoxelBoundingBox()
        lo = np.asarray(bmin, dtype=np.int64)
        shape = tuple(int(v) for v in np.asarray(bmax, dtype=np.int64) - lo + 1)
    arr = np.zeros(shape, dtype=_VDB_SCALARS[meta.valueTypeName])
    g.copyToArray(arr, ijk=tuple(int(v) for v in lo))
    if arr.dtype == np.bool_:
        arr = arr.view(np.uint8)
    index_to_world = _vdb_matrix(g, path)
    if spacing is None:
        spacing = info.get("spacing") or np.linalg.norm(index_to_world[:3, :3], axis=0)
    if value_range is None:
        value_range = info.get("value_range")
    vol = _make_volume(path, arr, spacing, value_range, info.get("name") or _stem(path.name))
    # grid frame -> our index space [0, n] -> file index (cell centres at integers) -> world
    shift = np.eye(4)
    shift[:3, 3] = lo - 0.5
    vol.file_matrix = index_to_world @ shift @ vol.world_to_index()
    if use_file_transform:
        vol.matrix = vol.file_matrix
    return vol


def _raycast_meta(g):
    try:
        text = g["raycast"]
    except (KeyError, TypeError):
        return {}
    try:
        info = json.loads(text)
    except (TypeError, ValueError):
        return {}
    return info if isinstance(info, dict) else {}


def _vdb_matrix(g, path):
    """The grid's index-to-world map as a 4x4 column-vector matrix."""
    t = g.transform
    if not t.isLinear:
        raise ValueError(f"{path}: grid {g.name!r} has a non-linear ({t.typeName}) transform; "
                         "only linear transforms are supported")
    o = np.asarray(t.indexToWorld((0.0, 0.0, 0.0)), dtype=np.float64)
    m = np.eye(4)
    for axis, unit in enumerate(np.eye(3)):
        m[:3, axis] = np.asarray(t.indexToWorld(tuple(unit)), dtype=np.float64) - o
    m[:3, 3] = o
    return m
