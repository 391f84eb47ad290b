"""Point-cloud input/output for scenes sent to the service or read from disk: PLY, PCD, XYZ text, ``.npy``, raw float32.

    from dme.geometry.pointcloud_io import load_point_cloud, save_ply
    cloud = load_point_cloud("scene.ply")                 # format from the extension
    cloud = load_point_cloud(request_body, format="pcd")  # bytes (e.g. an HTTP body); format sniffed if None
    save_ply("out.ply", cloud.points, cloud.colors)

Every bytes parser is our own (Open3D's ``read_point_cloud_from_bytes`` only knows ``xyz``), so a request body is
never written to disk. Every failure is a :class:`PointCloudError` (a ``ValueError``) whose message is meant for the
person who sent the file: it says what is wrong and what to send instead. Supported:

* PLY ``ascii``, ``binary_little_endian`` and ``binary_big_endian``; vertex properties ``x, y, z`` of any scalar type
  and optional ``red, green, blue`` (uchar → /255, float kept); other elements (faces) after the vertices are ignored.
* PCD ``ascii``, ``binary`` and ``binary_compressed`` (LZF, PCL's column-major layout; our own decompressor,
  :func:`lzf_decompress`); fields ``x y z`` and optional ``rgb`` / ``rgba`` (packed) or ``r g b``.
* XYZ text: one point per line, ``x y z [r g b]`` separated by spaces or commas; ``#`` comments.
* ``.npy``: an (N,3) or (N,6) numeric array, read with ``allow_pickle=False`` — object (pickled) arrays are refused.
* raw: little-endian float32, N×3 values, no header.

Run the tests: ``pytest tests/geometry/test_pointcloud_io.py tests/geometry/test_pcd_compressed.py``.
"""

from __future__ import annotations

import functools
import io
import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

DEFAULT_MAX_POINTS = 2_000_000
MIN_EXTENT_M = 1e-6  # a cloud whose largest bounding-box side is below this is degenerate
MAX_EXTENT_M = 1000.0  # larger clouds are almost surely not in metres
FORMATS = ("ply", "pcd", "xyz", "npy", "raw")
_EXTENSIONS = {".ply": "ply", ".pcd": "pcd", ".xyz": "xyz", ".txt": "xyz", ".csv": "xyz", ".npy": "npy"}
_EXTENSIONS |= {".raw": "raw", ".bin": "raw", ".f32": "raw"}
_MAX_HEADER_BYTES = 64 * 1024


class PointCloudError(ValueError):
    """A point cloud that cannot be used; the message tells the sender what to fix."""


@dataclass(frozen=True, eq=False)
class PointCloud:
    """Points (N,3) float32 in metres and optional colours (N,3) float32 in [0, 1]."""

    points: np.ndarray
    colors: np.ndarray | None = None
    rows: np.ndarray | None = None  # with drop_nonfinite: each point's row in the file (None: nothing dropped)

    def __len__(self) -> int:
        return int(self.points.shape[0])


# --------------------------------------------------------------------------------------------------------------
# validation


def validate_point_cloud(points: object, max_points: int = DEFAULT_MAX_POINTS, what: str = "point cloud") -> np.ndarray:
    """Return ``points`` as a C-contiguous (N,3) float32 array or raise :class:`PointCloudError` saying what to fix.

    Refused: a non-numeric value, a shape other than (N,3), no points, NaN/inf coordinates, more than ``max_points``
    points, all points equal (zero extent) and an extent over 1 km (not metres).
    """
    try:
        arr = np.asarray(points)
    except (TypeError, ValueError) as exc:
        raise PointCloudError(f"{what}: not a numeric array ({exc}); send N×3 coordinates in metres") from None
    if arr.dtype.kind not in "fiu":
        raise PointCloudError(f"{what}: values of type {arr.dtype} are not numbers; send N×3 coordinates in metres")
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise PointCloudError(f"{what}: shape {arr.shape} is not N×3; send one (x, y, z) row per point")
    n = arr.shape[0]
    if n == 0:
        raise PointCloudError(f"{what}: contains no points; send at least one (x, y, z) point")
    if n > max_points:
        raise PointCloudError(
            f"{what}: {n:,} points is more than the limit of {max_points:,}; downsample it (e.g. a 5 mm voxel grid)"
        )
    arr = np.ascontiguousarray(arr, dtype=np.float32)
    finite = np.isfinite(arr).all(axis=1)
    if not finite.all():
        bad = int(np.count_nonzero(~finite))
        first = int(np.argmin(finite))
        raise PointCloudError(
            f"{what}: {bad:,} of {n:,} points have NaN or infinite coordinates (first: point {first}); "
            "remove invalid points before sending"
        )
    extent = float((arr.max(axis=0) - arr.min(axis=0)).max())
    if extent < MIN_EXTENT_M:
        raise PointCloudError(
            f"{what}: all {n:,} points are at the same position (zero extent); send a real scan of the scene"
        )
    if extent > MAX_EXTENT_M:
        raise PointCloudError(
            f"{what}: extent {extent:.4g} exceeds {MAX_EXTENT_M:g} m; coordinates must be in metres (millimetres?)"
        )
    return arr


def _validate_colors(colors: np.ndarray | None, n: int, what: str) -> np.ndarray | None:
    if colors is None:
        return None
    c = np.asarray(colors, dtype=np.float32)
    if c.shape != (n, 3):
        raise PointCloudError(f"{what}: colours have shape {c.shape}, expected ({n}, 3)")
    if not np.isfinite(c).all():
        raise PointCloudError(f"{what}: colours contain NaN or infinite values")
    if c.size and c.max() > 1.0:  # 0..255 given as floats
        c = c / 255.0
    return np.ascontiguousarray(np.clip(c, 0.0, 1.0), dtype=np.float32)


# --------------------------------------------------------------------------------------------------------------
# format detection


def detect_format(data: bytes, name: str | None = None) -> str:
    """Guess the format from a file name's extension, else from the content (magic bytes, text, length)."""
    if name is not None:
        ext = Path(name).suffix.lower()
        if ext in _EXTENSIONS:
            return _EXTENSIONS[ext]
    head = data[:256]
    if head.startswith(b"ply"):
        return "ply"
    if head.startswith(b"\x93NUMPY"):
        return "npy"
    text = head.lstrip()
    if re.match(rb"(#[^\n]*\.PCD|VERSION|FIELDS)", text):
        return "pcd"
    if head and all(32 <= b < 127 or b in (9, 10, 13) for b in head):
        return "xyz"
    if len(data) and len(data) % 12 == 0:
        return "raw"
    raise PointCloudError(
        "could not recognise the point-cloud format; send PLY, PCD, XYZ text, .npy or raw float32 (N×3) "
        f"and name the format explicitly (one of {', '.join(FORMATS)})"
    )


def load_point_cloud(
    source: str | Path | bytes | bytearray | memoryview,
    format: str | None = None,
    max_points: int = DEFAULT_MAX_POINTS,
    drop_nonfinite: bool = False,
) -> PointCloud:
    """Read a point cloud from a path or from bytes and validate it (:func:`validate_point_cloud`).

    ``format`` is one of ``ply, pcd, xyz, npy, raw``; when None it comes from the file extension or is sniffed
    from the content. ``drop_nonfinite`` removes NaN/inf points (organised Kinect PCDs mark holes with NaN)
    instead of refusing the cloud.
    """
    name: str | None = None
    if isinstance(source, str | Path):
        name = str(source)
        try:
            data = Path(source).read_bytes()
        except OSError as exc:
            raise PointCloudError(f"cannot read point-cloud file {name!r}: {exc.strerror or exc}") from None
    elif isinstance(source, bytes | bytearray | memoryview):
        data = bytes(source)
    else:
        raise PointCloudError(f"expected a path or bytes, got {type(source).__name__}")
    if not data:
        raise PointCloudError("the point-cloud data is empty (0 bytes); send a PLY, PCD, XYZ, .npy or raw file")
    fmt = format.lower().lstrip(".") if format else detect_format(data, name)
    if fmt == "txt":
        fmt = "xyz"
    parsers = {"ply": _parse_ply, "pcd": _parse_pcd, "xyz": _parse_xyz, "npy": _parse_npy, "raw": _parse_raw}
    if fmt not in parsers:
        raise PointCloudError(f"unknown point-cloud format {format!r}; use one of {', '.join(FORMATS)}")
    points, colors = parsers[fmt](data, max_points)
    what = f"{fmt.upper()} point cloud"
    rows = None
    if drop_nonfinite and points.ndim == 2 and points.shape[1:] == (3,):
        keep = np.isfinite(points).all(axis=1)
        if not keep.all():
            if not keep.any():
                raise PointCloudError(
                    f"{what}: all {len(points):,} points have NaN or infinite coordinates; send a cloud with depth"
                )
            rows = np.flatnonzero(keep)
            points = points[keep]
            colors = None if colors is None else colors[keep]
    pts = validate_point_cloud(points, max_points, what)
    return PointCloud(pts, _validate_colors(colors, pts.shape[0], what), rows)


def _check_count(n: int, max_points: int, fmt: str) -> None:
    if n > max_points:
        raise PointCloudError(
            f"{fmt}: {n:,} points is more than the limit of {max_points:,}; downsample it (e.g. a 5 mm voxel grid)"
        )


# --------------------------------------------------------------------------------------------------------------
# PLY

_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}  # fmt: skip


@dataclass
class _PlyElement:
    name: str
    count: int
    props: list[tuple[str, str]]  # (name, numpy type); list properties have type "list:<count>:<item>"


def _split_header(data: bytes, end_marker: bytes, fmt: str) -> tuple[list[str], int]:
    end = data.find(end_marker, 0, _MAX_HEADER_BYTES)
    if end < 0:
        raise PointCloudError(
            f"{fmt}: malformed header: no '{end_marker.decode().strip()}' line in the first "
            f"{_MAX_HEADER_BYTES // 1024} KiB; the file is truncated or not a {fmt} file"
        )
    body = end + len(end_marker)
    if data[body : body + 2] == b"\r\n":
        body += 2
    elif data[body : body + 1] in (b"\n", b"\r"):
        body += 1
    try:
        text = data[:end].decode("ascii")
    except UnicodeDecodeError:
        raise PointCloudError(f"{fmt}: malformed header: it contains non-ASCII bytes") from None
    return [ln.strip() for ln in text.replace("\r", "\n").split("\n")], body


def _parse_ply(data: bytes, max_points: int) -> tuple[np.ndarray, np.ndarray | None]:
    if not data.startswith(b"ply"):
        raise PointCloudError("PLY: malformed header: the file must start with the line 'ply'")
    lines, body = _split_header(data, b"end_header", "PLY")
    encoding = None
    elements: list[_PlyElement] = []
    for i, line in enumerate(lines[1:], start=2):
        if not line or line.startswith(("comment", "obj_info")):
            continue
        parts = line.split()
        key = parts[0]
        if key == "format":
            if len(parts) < 2 or parts[1] not in ("ascii", "binary_little_endian", "binary_big_endian"):
                raise PointCloudError(f"PLY: malformed header line {i} {line!r}: unknown format")
            encoding = parts[1]
        elif key == "element":
            if len(parts) != 3 or not parts[2].isdigit():
                raise PointCloudError(f"PLY: malformed header line {i} {line!r}: expected 'element <name> <count>'")
            elements.append(_PlyElement(parts[1], int(parts[2]), []))
        elif key == "property":
            if not elements:
                raise PointCloudError(f"PLY: malformed header line {i}: a property before any element")
            if len(parts) == 5 and parts[1] == "list":
                if parts[2] not in _PLY_TYPES or parts[3] not in _PLY_TYPES:
                    raise PointCloudError(f"PLY: malformed header line {i} {line!r}: unknown list type")
                elements[-1].props.append((parts[4], f"list:{_PLY_TYPES[parts[2]]}:{_PLY_TYPES[parts[3]]}"))
            elif len(parts) == 3 and parts[1] in _PLY_TYPES:
                elements[-1].props.append((parts[2], _PLY_TYPES[parts[1]]))
            else:
                raise PointCloudError(f"PLY: malformed header line {i} {line!r}: unknown property type")
        else:
            raise PointCloudError(f"PLY: malformed header line {i} {line!r}: unknown keyword {key!r}")
    if encoding is None:
        raise PointCloudError("PLY: malformed header: no 'format' line (ascii or binary_little_endian)")
    vidx = next((k for k, e in enumerate(elements) if e.name == "vertex"), None)
    if vidx is None:
        raise PointCloudError("PLY: malformed header: no 'element vertex <count>' line")
    vertex = elements[vidx]
    names = [p[0] for p in vertex.props]
    for axis in "xyz":
        if axis not in names:
            raise PointCloudError(f"PLY: the vertex element has no '{axis}' property; x, y and z are required")
    if any(t.startswith("list") for _, t in vertex.props):
        raise PointCloudError("PLY: list properties inside the vertex element are not supported")
    _check_count(vertex.count, max_points, "PLY")
    if encoding == "ascii":
        table = _ply_ascii_vertices(data[body:], elements[:vidx], vertex)
    else:
        table = _ply_binary_vertices(data, body, elements[:vidx], vertex, "<" if "little" in encoding else ">")
    cols = {name: table[:, k] for k, name in enumerate(names)}
    points = np.stack([cols["x"], cols["y"], cols["z"]], axis=1)
    colors = None
    for r, g, b in (("red", "green", "blue"), ("r", "g", "b"), ("diffuse_red", "diffuse_green", "diffuse_blue")):
        if r in cols and g in cols and b in cols:
            colors = np.stack([cols[r], cols[g], cols[b]], axis=1).astype(np.float32)
            if dict(vertex.props)[r] in ("u1", "i1"):
                colors = colors / 255.0
            elif dict(vertex.props)[r] in ("u2", "i2"):
                colors = colors / 65535.0
            break
    return points, colors


def _ply_ascii_vertices(body: bytes, before: list[_PlyElement], vertex: _PlyElement) -> np.ndarray:
    lines = body.split(b"\n")
    skip = 0
    for e in before:
        skip += e.count
    rows = lines[skip : skip + vertex.count]
    if len(rows) < vertex.count or (vertex.count and not rows[-1].strip()):
        have = sum(1 for r in rows if r.strip())
        raise PointCloudError(
            f"PLY: truncated file: the header declares {vertex.count:,} vertices but only {have:,} lines follow"
        )
    n_props = len(vertex.props)
    try:
        table = np.loadtxt(io.BytesIO(b"\n".join(rows)), dtype=np.float64, ndmin=2, usecols=range(n_props))
    except ValueError as exc:
        raise PointCloudError(
            f"PLY: malformed or truncated vertex data ({exc}); each of the {vertex.count:,} vertex lines needs "
            f"{n_props} numbers"
        ) from None
    if vertex.count == 0:
        return np.zeros((0, n_props))
    if table.shape != (vertex.count, n_props):
        raise PointCloudError(f"PLY: malformed vertex data: expected {vertex.count} rows of {n_props} numbers")
    return table


def _ply_binary_vertices(
    data: bytes, offset: int, before: list[_PlyElement], vertex: _PlyElement, endian: str
) -> np.ndarray:
    for e in before:  # skip elements stored before the vertices (only fixed-size ones)
        if any(t.startswith("list") for _, t in e.props):
            raise PointCloudError(f"PLY: element {e.name!r} with list properties before the vertices is not supported")
        offset += e.count * sum(np.dtype(t).itemsize for _, t in e.props)
    dtype = np.dtype([(f"p{k}", endian + t) for k, (_, t) in enumerate(vertex.props)])
    need = vertex.count * dtype.itemsize
    have = len(data) - offset
    if have < need:
        raise PointCloudError(
            f"PLY: truncated file: the header declares {vertex.count:,} vertices ({need:,} bytes) but only "
            f"{max(have, 0):,} bytes of data follow"
        )
    rec = np.frombuffer(data, dtype=dtype, count=vertex.count, offset=offset)
    return np.stack([rec[f"p{k}"].astype(np.float64) for k in range(len(vertex.props))], axis=1).reshape(
        vertex.count, len(vertex.props)
    )


# --------------------------------------------------------------------------------------------------------------
# PCD

_PCD_TYPES = {("F", 4): "f4", ("F", 8): "f8", ("U", 1): "u1", ("U", 2): "u2", ("U", 4): "u4", ("U", 8): "u8"}
_PCD_TYPES |= {("I", 1): "i1", ("I", 2): "i2", ("I", 4): "i4", ("I", 8): "i8"}


def _parse_pcd(data: bytes, max_points: int) -> tuple[np.ndarray, np.ndarray | None]:
    m = re.search(rb"^DATA[ \t]+(\S+)[ \t]*(\r?\n|$)", data[:_MAX_HEADER_BYTES], flags=re.MULTILINE)
    if m is None:
        raise PointCloudError("PCD: malformed header: no 'DATA ascii|binary' line; the file is truncated or not PCD")
    body = m.end()
    try:
        header_text = data[: m.start()].decode("ascii")
    except UnicodeDecodeError:
        raise PointCloudError("PCD: malformed header: it contains non-ASCII bytes") from None
    mode = m.group(1).decode("ascii", "replace").lower()
    header: dict[str, list[str]] = {}
    for line in header_text.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            key, *vals = line.split()
            header[key.upper()] = vals
    fields = header.get("FIELDS")
    if not fields:
        raise PointCloudError("PCD: malformed header: no FIELDS line")
    nf = len(fields)
    try:
        sizes = [int(s) for s in header.get("SIZE", ["4"] * nf)]
        types = [t.upper() for t in header.get("TYPE", ["F"] * nf)]
        counts = [int(c) for c in header.get("COUNT", ["1"] * nf)]
        width = int(header.get("WIDTH", ["0"])[0])
        height = int(header.get("HEIGHT", ["1"])[0])
        n = int(header["POINTS"][0]) if "POINTS" in header else width * height
    except (ValueError, IndexError, KeyError):
        raise PointCloudError("PCD: malformed header: SIZE/COUNT/WIDTH/HEIGHT/POINTS must be integers") from None
    if not (len(sizes) == len(types) == len(counts) == nf):
        raise PointCloudError("PCD: malformed header: FIELDS, SIZE, TYPE and COUNT must have the same length")
    for axis in "xyz":
        if axis not in fields:
            raise PointCloudError(f"PCD: no '{axis}' field; x, y and z are required")
    if n < 0:
        raise PointCloudError("PCD: malformed header: negative POINTS")
    _check_count(n, max_points, "PCD")
    columns: list[tuple[str, str]] = []  # expanded (name, dtype) per scalar column
    for f, s, t, c in zip(fields, sizes, types, counts, strict=True):
        if (t, s) not in _PCD_TYPES:
            raise PointCloudError(f"PCD: malformed header: field {f!r} has unsupported TYPE {t} SIZE {s}")
        columns += [(f if c == 1 else f"{f}_{k}", _PCD_TYPES[(t, s)]) for k in range(c)]
    if mode == "ascii":
        text = data[body:]
        try:
            table = np.loadtxt(io.BytesIO(text), dtype=np.float64, ndmin=2, max_rows=n) if n else np.zeros((0, 0))
        except ValueError as exc:
            raise PointCloudError(
                f"PCD: malformed ascii data ({exc}); each line needs {len(columns)} numbers"
            ) from None
        if n and (table.shape[0] < n):
            raise PointCloudError(
                f"PCD: truncated file: the header declares {n:,} points but only {table.shape[0]:,} lines follow"
            )
        if n and table.shape[1] != len(columns):
            raise PointCloudError(
                f"PCD: malformed ascii data: {table.shape[1]} numbers per line, expected {len(columns)}"
            )
        col = {name: table[:, k] if n else np.zeros(0) for k, (name, _) in enumerate(columns)}
        raw_rgb = {
            name: table[:, k].astype(t) if t[0] == "f" else table[:, k].astype(np.uint32)
            for k, (name, t) in enumerate(columns)
            if name in ("rgb", "rgba") and n
        }
    elif mode == "binary":
        dtype = np.dtype([(name, "<" + t) for name, t in columns])
        need = n * dtype.itemsize
        have = len(data) - body
        if have < need:
            raise PointCloudError(
                f"PCD: truncated file: the header declares {n:,} points ({need:,} bytes) but only {have:,} bytes follow"
            )
        rec = np.frombuffer(data, dtype=dtype, count=n, offset=body)
        col = {name: rec[name].astype(np.float64) for name, _ in columns}
        raw_rgb = {name: rec[name] for name, _ in columns if name in ("rgb", "rgba")}
    elif mode == "binary_compressed":
        # uint32 compressed size, uint32 uncompressed size, LZF data; uncompressed: each field's n values in turn
        if len(data) - body < 8:
            raise PointCloudError("PCD: truncated file: binary_compressed data has no size header")
        csize, usize = (int(v) for v in np.frombuffer(data, "<u4", count=2, offset=body))
        itemsizes = [np.dtype(t).itemsize for _, t in columns]
        if usize != n * sum(itemsizes):
            raise PointCloudError(
                f"PCD: malformed binary_compressed data: {usize:,} uncompressed bytes for {n:,} points of "
                f"{sum(itemsizes)} bytes each"
            )
        if len(data) - body - 8 < csize:
            raise PointCloudError(
                f"PCD: truncated file: {csize:,} compressed bytes declared, {len(data) - body - 8:,} follow"
            )
        raw = lzf_decompress(data[body + 8 : body + 8 + csize], usize) if n else b""
        col, raw_rgb, off = {}, {}, 0
        for (name, t), size in zip(columns, itemsizes, strict=True):
            values = np.frombuffer(raw, "<" + t, count=n, offset=off)
            off += n * size
            col[name] = values.astype(np.float64)
            if name in ("rgb", "rgba"):
                raw_rgb[name] = values
    else:
        raise PointCloudError(f"PCD: malformed header: unknown DATA mode {mode!r} (use ascii, binary, ...)")
    points = np.stack([col["x"], col["y"], col["z"]], axis=1)
    colors = None
    if raw_rgb:
        packed = next(iter(raw_rgb.values()))
        packed = np.asarray(packed)
        u = packed.astype(np.float32).view(np.uint32) if packed.dtype.kind == "f" else packed.astype(np.uint32)
        colors = np.stack([(u >> 16) & 255, (u >> 8) & 255, u & 255], axis=1).astype(np.float32) / 255.0
    elif all(k in col for k in "rgb"):
        colors = np.stack([col["r"], col["g"], col["b"]], axis=1).astype(np.float32)
    return points, colors


@functools.cache
def _lzf_kernel():  # type: ignore[no-untyped-def]
    import numba

    @numba.njit(cache=True, nogil=True)
    def kernel(src: np.ndarray, dst: np.ndarray) -> int:
        """liblzf's ``lzf_decompress``: bytes written, or -1 (corrupt input) / -2 (output would overflow)."""
        ip, op, n_in, n_out = 0, 0, src.shape[0], dst.shape[0]
        while ip < n_in:
            ctrl = np.int64(src[ip])
            ip += 1
            if ctrl < 32:  # a literal run of ctrl + 1 bytes
                ctrl += 1
                if op + ctrl > n_out:
                    return -2
                if ip + ctrl > n_in:
                    return -1
                dst[op : op + ctrl] = src[ip : ip + ctrl]
                ip += ctrl
                op += ctrl
            else:  # a back reference: length (3 bits, + a byte when 7) and offset (5 bits + a byte)
                length = ctrl >> 5
                if length == 7:
                    if ip >= n_in:
                        return -1
                    length += np.int64(src[ip])
                    ip += 1
                if ip >= n_in:
                    return -1
                ref = op - ((ctrl & 0x1F) << 8) - 1 - np.int64(src[ip])
                ip += 1
                length += 2
                if op + length > n_out:
                    return -2
                if ref < 0:
                    return -1
                for k in range(length):  # byte by byte: the reference may overlap the output
                    dst[op + k] = dst[ref + k]
                op += length
        return op

    return kernel


def lzf_decompress(data: bytes, size: int) -> bytes:
    """LZF-decompress ``data`` into exactly ``size`` bytes (PCD ``binary_compressed``); PointCloudError if the data
    is corrupt or does not decompress to ``size`` bytes."""
    dst = np.empty(size, np.uint8)
    got = int(_lzf_kernel()(np.frombuffer(data, np.uint8), dst))
    if got != size:
        why = {-1: "corrupt", -2: "longer than declared"}.get(got, f"{got:,} bytes, not {size:,}")
        raise PointCloudError(f"PCD: binary_compressed data does not decompress ({why}); re-save the file")
    return dst.tobytes()


# --------------------------------------------------------------------------------------------------------------
# XYZ text, npy, raw


def _parse_xyz(data: bytes, max_points: int) -> tuple[np.ndarray, np.ndarray | None]:
    text = data.replace(b",", b" ").replace(b";", b" ")
    try:
        with warnings.catch_warnings():  # numpy warns that blank/comment lines do not count towards max_rows
            warnings.simplefilter("ignore", UserWarning)
            table = np.loadtxt(io.BytesIO(text), dtype=np.float64, ndmin=2, comments="#", max_rows=max_points + 1)
    except ValueError as exc:
        raise PointCloudError(
            f"XYZ text: malformed data ({exc}); send one point per line as 'x y z' or 'x y z r g b'"
        ) from None
    if table.size == 0:
        raise PointCloudError("XYZ text: contains no points; send one point per line as 'x y z'")
    if table.shape[1] not in (3, 6, 4, 7):
        raise PointCloudError(
            f"XYZ text: {table.shape[1]} numbers per line; send 'x y z' or 'x y z r g b' (optionally one extra value)"
        )
    _check_count(table.shape[0], max_points, "XYZ text")
    colors = table[:, 3:6].astype(np.float32) if table.shape[1] in (6, 7) else None
    return table[:, :3], colors


def _parse_npy(data: bytes, max_points: int) -> tuple[np.ndarray, np.ndarray | None]:
    try:
        arr = np.load(io.BytesIO(data), allow_pickle=False)
    except ValueError as exc:
        if "pickle" in str(exc).lower():
            raise PointCloudError(
                ".npy: the array holds Python objects (pickled data), which is refused for safety; "
                "save a plain float array, e.g. np.save(f, points.astype(np.float32))"
            ) from None
        raise PointCloudError(f".npy: malformed or truncated file ({exc})") from None
    except (OSError, EOFError) as exc:
        raise PointCloudError(f".npy: malformed or truncated file ({exc})") from None
    if not isinstance(arr, np.ndarray):
        raise PointCloudError(".npy: expected a single array (an .npz archive was sent)")
    if arr.dtype.names:  # structured array with x, y, z fields
        if not all(k in arr.dtype.names for k in "xyz"):
            raise PointCloudError(".npy: a structured array needs fields x, y and z")
        pts = np.stack([arr["x"], arr["y"], arr["z"]], axis=-1).reshape(-1, 3)
        return pts, None
    if arr.dtype.kind not in "fiu":
        raise PointCloudError(f".npy: dtype {arr.dtype} is not numeric; save float32 coordinates")
    if arr.ndim == 2 and arr.shape[1] == 6:
        _check_count(arr.shape[0], max_points, ".npy")
        return arr[:, :3], arr[:, 3:6].astype(np.float32)
    if arr.ndim == 2 and arr.shape[0] > max_points:
        _check_count(arr.shape[0], max_points, ".npy")
    return arr, None


def _parse_raw(data: bytes, max_points: int) -> tuple[np.ndarray, np.ndarray | None]:
    if len(data) % 12:
        raise PointCloudError(
            f"raw float32: {len(data):,} bytes is not a multiple of 12 (3 float32 per point); the data is truncated "
            "or not little-endian float32 x, y, z"
        )
    _check_count(len(data) // 12, max_points, "raw float32")
    return np.frombuffer(data, dtype="<f4").reshape(-1, 3), None


# --------------------------------------------------------------------------------------------------------------
# writing (for tests and clients)


def _color_bytes(colors: np.ndarray, n: int) -> np.ndarray:
    c = np.asarray(colors, dtype=np.float64)
    if c.shape != (n, 3):
        raise PointCloudError(f"colours have shape {c.shape}, expected ({n}, 3)")
    if c.max(initial=0.0) <= 1.0:
        c = c * 255.0
    return np.clip(np.rint(c), 0, 255).astype(np.uint8)


def ply_bytes(points: np.ndarray, colors: np.ndarray | None = None, binary: bool = True) -> bytes:
    """PLY file contents: float x, y, z (+ uchar red, green, blue); binary little-endian or ascii."""
    pts = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    n = pts.shape[0]
    props = ["property float x", "property float y", "property float z"]
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    if colors is not None:
        props += ["property uchar red", "property uchar green", "property uchar blue"]
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
    fmt = "binary_little_endian" if binary else "ascii"
    header = "\n".join(["ply", f"format {fmt} 1.0", "comment dme", f"element vertex {n}", *props, "end_header", ""])
    if binary:
        rec = np.empty(n, dtype=np.dtype(fields))
        rec["x"], rec["y"], rec["z"] = pts[:, 0], pts[:, 1], pts[:, 2]
        if colors is not None:
            cb = _color_bytes(colors, n)
            rec["red"], rec["green"], rec["blue"] = cb[:, 0], cb[:, 1], cb[:, 2]
        return header.encode("ascii") + rec.tobytes()
    rows = [" ".join(repr(float(v)) for v in p) for p in pts]
    if colors is not None:
        cb = _color_bytes(colors, n)
        rows = [f"{r} {c[0]} {c[1]} {c[2]}" for r, c in zip(rows, cb, strict=True)]
    return (header + "\n".join(rows) + ("\n" if rows else "")).encode("ascii")


def save_ply(path: str | Path, points: np.ndarray, colors: np.ndarray | None = None, binary: bool = True) -> None:
    """Write a PLY file (see :func:`ply_bytes`)."""
    Path(path).write_bytes(ply_bytes(points, colors, binary))


def pcd_bytes(points: np.ndarray, colors: np.ndarray | None = None, binary: bool = True) -> bytes:
    """PCD v0.7 file contents: float x y z (+ packed float rgb); DATA binary or ascii."""
    pts = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    n = pts.shape[0]
    has_rgb = colors is not None
    fields = "x y z rgb" if has_rgb else "x y z"
    k = 4 if has_rgb else 3
    header = (
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n"
        f"FIELDS {fields}\nSIZE {' '.join(['4'] * k)}\nTYPE {' '.join(['F'] * k)}\nCOUNT {' '.join(['1'] * k)}\n"
        f"WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {'binary' if binary else 'ascii'}\n"
    )
    table = np.empty((n, k), dtype=np.float32)
    table[:, :3] = pts
    if has_rgb:
        cb = _color_bytes(colors, n).astype(np.uint32)
        table[:, 3] = ((cb[:, 0] << 16) | (cb[:, 1] << 8) | cb[:, 2]).view(np.float32)
    if binary:
        return header.encode("ascii") + table.astype("<f4").tobytes()
    rows = []
    for row in table:
        vals = [repr(float(v)) for v in row[:3]]
        if has_rgb:
            vals.append(repr(float(row[3])))  # TYPE F: the packed float's value, as PCL writes it
        rows.append(" ".join(vals))
    return (header + "\n".join(rows) + ("\n" if rows else "")).encode("ascii")


def save_pcd(path: str | Path, points: np.ndarray, colors: np.ndarray | None = None, binary: bool = True) -> None:
    """Write a PCD file (see :func:`pcd_bytes`)."""
    Path(path).write_bytes(pcd_bytes(points, colors, binary))
