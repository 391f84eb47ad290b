"""Publish a copy of an artifact whose library carries part points (pose refinement), without rebuilding it.

    .venv/bin/python scripts/add_part_points.py artifacts/default artifacts/default-parts

For an artifact built before the library stored part points (``index_builder.library``): regenerates its dataset
from the manifest's name and options, refuses unless the content hash matches the manifest's, adds each library
row's down-sampled part cloud (``index_builder.builder.library_part_clouds``), copies every other file unchanged
and publishes the result atomically at the target (a new manifest, so a new artifact version). Everything the
artifact answered before (model, index, segment database) is byte-identical; only ``library.*`` and the manifest
change. A fresh ``dme build-index`` stores part points by itself.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from dme.data.loading import load_dataset
from index_builder.artifact import MANIFEST, list_files, publish, temp_dir_for, verify_artifact, write_manifest
from index_builder.builder import library_part_clouds
from index_builder.library import LIBRARY_JSON, LIBRARY_NPZ, Library


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("source", type=Path)
    p.add_argument("target", type=Path)
    args = p.parse_args(argv)
    manifest = verify_artifact(args.source)
    cfg = manifest["config"]
    ds = load_dataset(cfg["dataset"], cfg.get("data_path"), **cfg.get("dataset_options", {}))
    if ds.content_hash != manifest["dataset"]["content_hash"]:
        raise SystemExit(f"{args.source}: the regenerated dataset's content hash differs from the manifest's")
    lib = Library.load(args.source)
    clouds, of_row = library_part_clouds(ds, lib.entries)
    sizes = np.array([len(c) for c in clouds], np.int64)
    lib = replace(
        lib,
        part_offsets=np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64),
        part_points=np.concatenate(clouds).astype(np.float32),
        part_of_row=np.asarray(of_row, np.int32),
    )
    with temp_dir_for(args.target) as tmp:
        for rel in list_files(args.source):
            if rel in (MANIFEST, LIBRARY_NPZ, LIBRARY_JSON):
                continue
            (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(args.source / rel, tmp / rel)
        lib.save(tmp)
        info = {k: v for k, v in manifest.items() if k not in ("files", "artifact_version", "format_version")}
        info["part_points"] = {"parts": len(clouds), "points": len(lib.part_points), "from": str(args.source)}
        new = write_manifest(tmp, info)
        publish(tmp, args.target)
    print(f"{args.target}: version {new['artifact_version']}, {len(clouds)} part clouds", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
