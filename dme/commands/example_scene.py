"""``dme example-scene``: write one single-view scene of the household world (kitchen and home appliances at their
true size, seen by the RealSense-like sensor model) as a PLY file, with instructions for its parts, to try the
service's scene route on something that looks like a real depth view.

    dme example-scene --out scene.ply                 # prints the object, the sensor origin and instructions
    dme example-scene --out scene.ply --seed 4 --object 1
    curl -s -X POST "localhost:8000/v1/infer?instruction=open%20the%20top%20drawer&sensor_origin=..." \\
        -H 'Content-Type: model/ply' --data-binary @scene.ply

The scene is generated (seeded, deterministic) by :mod:`dme.data.synthetic.household`; nothing is downloaded. The
cloud is in the world frame (metres, z up); pass the printed ``sensor_origin`` with the request.
"""

from __future__ import annotations

import argparse
import json

HELP = "write one household-world depth view (PLY) and instructions for its parts"


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "example-scene", help=HELP, description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    p.add_argument("--out", required=True, help="the PLY file to write")
    p.add_argument("--seed", type=int, default=0, help="the household world's seed")
    p.add_argument("--object", type=int, default=0, help="which of the seed's first objects (0-based, < 8)")
    return p


def run(args: argparse.Namespace) -> int:
    from dme.data.synthetic import SyntheticConfig, generate
    from dme.geometry.pointcloud_io import save_ply

    if not 0 <= args.object < 8:
        raise SystemExit(f"example-scene: --object {args.object}: choose 0..7")
    ds = generate(SyntheticConfig(world="household", seed=args.seed, n_objects=args.object + 1))
    oid = sorted(ds.scenes)[args.object]
    scene = ds.scenes[oid]
    save_ply(args.out, scene.points)
    texts = sorted({p.instruction.text or " ".join(p.instruction.tokens) for p in ds.pairs if p.object_id == oid})
    print(
        json.dumps(
            {
                "file": str(args.out),
                "object": oid,
                "points": len(scene.points),
                "sensor_origin": [round(float(v), 4) for v in scene.sensor_origin],
                "parts": list(scene.part_names),
                "instructions": texts,
            },
            indent=1,
        )
    )
    return 0
