"""``dme-client``: command line of the DME client.

    dme-client infer scene.ply "Pull the handle"            # whole scene
    dme-client infer scene.ply "Open the lid" "Pour water"   # a manual: one instruction per step
    dme-client infer scene.ply "Pull the handle" --html view.html   # also a self-contained 3-D view of the answer
    dme-client infer-part part.npy "Turn the knob" --k 3
    dme-client index | dme-client trajectory 12 | dme-client health

``--url`` (default $DME_URL or http://localhost:8000), ``--api-key`` (default $DME_API_KEY).
Prints JSON; exits 1 with the server's message on an error.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

from dme_client.client import DMEClient
from dme_client.errors import DMEError
from dme_client.models import SceneResult

_LANG_FUSION = (
    "weight of the language similarity to the library instructions (0 = the paper's retrieval; default: the server's)"
)
_MOTION_INTENT = "weight of the motion-intent term (0 = off; default: the server's)"


def _jsonable(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: _jsonable(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, list | tuple):
        return [_jsonable(x) for x in obj]
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    return obj


def _infer_with_html(c: DMEClient, args: argparse.Namespace, instr: str | list[str]) -> SceneResult:
    """The scene answer (with runner-up candidates), its view written to ``args.html`` (viewer from the server)."""
    from dme_client.html import infer_json, viewer_assets, write_scene_html

    doc = infer_json(
        c, args.cloud, instr, args.k, args.sensor_origin, args.format, alternatives=4, lang_fusion=args.lang_fusion,
        motion_intent=args.motion_intent,
    )  # fmt: skip
    path = write_scene_html(args.html, viewer_assets(c), args.cloud, doc, args.sensor_origin, args.format)
    print(f"dme-client: wrote {path} ({path.stat().st_size / 1e6:.1f} MB)", file=sys.stderr)
    return SceneResult.from_json(doc)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="dme-client", description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--url", default=os.environ.get("DME_URL", "http://localhost:8000"))
    p.add_argument("--api-key", default=os.environ.get("DME_API_KEY"))
    p.add_argument("--timeout", type=float, default=30.0)
    sub = p.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("infer", help="scene point cloud + instruction(s)")
    s.add_argument("cloud")
    s.add_argument("instruction", nargs="+")
    s.add_argument("--k", type=int, default=1)
    s.add_argument("--sensor-origin", type=float, nargs=3, default=None)
    s.add_argument("--format", default=None, help="raw, npy, ply, pcd or xyz (default: from the extension)")
    s.add_argument("--html", default=None, metavar="OUT.html", help="also write the answer's 3-D view to one file")
    s.add_argument("--lang-fusion", type=float, default=None, help=_LANG_FUSION)
    s.add_argument("--motion-intent", type=float, default=None, help=_MOTION_INTENT)
    s = sub.add_parser("infer-part", help="pre-segmented part (part frame) + instruction")
    s.add_argument("cloud")
    s.add_argument("instruction")
    s.add_argument("--k", type=int, default=1)
    s.add_argument("--format", default=None)
    s.add_argument("--lang-fusion", type=float, default=None, help=_LANG_FUSION)
    s.add_argument("--motion-intent", type=float, default=None, help=_MOTION_INTENT)
    s = sub.add_parser("trajectory", help="a library trajectory by id")
    s.add_argument("id", type=int)
    sub.add_parser("index", help="the served artifact")
    sub.add_parser("health", help="liveness")
    args = p.parse_args(argv)
    try:
        with DMEClient(args.url, api_key=args.api_key, timeout=args.timeout) as c:
            if args.cmd == "infer":
                instr = args.instruction[0] if len(args.instruction) == 1 else args.instruction
                if args.html:
                    out: Any = _infer_with_html(c, args, instr)
                else:
                    out = c.infer(
                        args.cloud, instr, k=args.k, sensor_origin=args.sensor_origin, format=args.format,
                        lang_fusion=args.lang_fusion, motion_intent=args.motion_intent,
                    )  # fmt: skip
            elif args.cmd == "infer-part":
                out = c.infer_part(
                    args.cloud, args.instruction, k=args.k, format=args.format, lang_fusion=args.lang_fusion,
                    motion_intent=args.motion_intent,
                )  # fmt: skip
            elif args.cmd == "trajectory":
                out = c.trajectory(args.id)
            elif args.cmd == "index":
                out = c.index()
            else:
                out = {"ok": c.health()}
    except (DMEError, OSError, ValueError) as exc:
        print(f"dme-client: {exc}", file=sys.stderr)
        return 1
    try:
        print(json.dumps(_jsonable(out), indent=1), flush=True)
    except BrokenPipeError:  # `dme-client ... | head`: the reader left, which is not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
