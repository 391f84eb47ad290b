"""A screenshot of the scene viewer (``/ui/``) answering one scene, taken in headless Chromium: the service is
started on an artifact, a scene of a generated dataset is written as PLY and sent through the page's form.

    python scripts/ui_screenshot.py --artifact artifacts/default --out docs/img/ui-default.png
    python scripts/ui_screenshot.py --artifact A --dataset synthetic --pair 2 --instruction "Pull the handle"

Needs Chromium (``apt-get install -y chromium``). Prints the answer's segment size and the highlighted pixels.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO), str(REPO / "clients")]

from dme.data import load_dataset  # noqa: E402
from dme.geometry.pointcloud_io import ply_bytes  # noqa: E402
from service.browser import Chromium, count_color  # noqa: E402
from service.testing import serve_in_subprocess  # noqa: E402


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--artifact", default=str(REPO / "artifacts" / "default"))
    p.add_argument("--dataset", default="synthetic")
    p.add_argument("--n-objects", type=int, default=3)
    p.add_argument("--pair", type=int, default=0, help="index among the dataset's pairs that have a part")
    p.add_argument("--instruction", default=None, help="default: the pair's own instruction")
    p.add_argument("--k", type=int, default=1)
    p.add_argument("--size", type=int, nargs=2, default=(1200, 800), metavar=("W", "H"))
    p.add_argument("--out", type=Path, default=REPO / "runs" / "ui" / "ui.png")
    p.add_argument("--server-env", action="append", default=[], metavar="KEY=VALUE", help="DME_* for the service")
    args = p.parse_args()
    ds = load_dataset(args.dataset, n_objects=args.n_objects)
    pairs = [q for q in ds.pairs if q.part is not None and q.object_id in ds.scenes]
    if not 0 <= args.pair < len(pairs):
        p.error(f"--pair: {args.pair} not in 0..{len(pairs) - 1}")
    pair = pairs[args.pair]
    scene = ds.scenes[pair.object_id]
    text = args.instruction or pair.instruction.text or "Pull the handle"
    env = dict(kv.split("=", 1) for kv in args.server_env)
    with tempfile.TemporaryDirectory() as tmp, serve_in_subprocess(args.artifact, env, ready_timeout_s=300) as url:
        cloud = Path(tmp) / f"{pair.object_id}.ply"
        cloud.write_bytes(ply_bytes(scene.points))
        origin = ",".join(f"{v:.6f}" for v in scene.sensor_origin)
        with Chromium() as browser:
            page = browser.page(*args.size)
            page.goto(url + "/ui/")
            page.wait_for("document.body.dataset.state === 'idle'")
            page.set_files("input[name=file]", [cloud])
            js_text = text.replace("\\", "\\\\").replace("'", "\\'")
            page.evaluate(
                "(() => { const f = document.getElementById('query');"
                f" f.instruction.value = '{js_text}'; f.k.value = '{args.k}'; f.sensor_origin.value = '{origin}';"
                " document.getElementById('send').click(); })()"
            )
            page.wait_for("['done', 'error'].includes(document.body.dataset.state)", timeout_s=300)
            status = page.evaluate("document.getElementById('status').textContent")
            png = page.screenshot()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_bytes(png)
    print(f"{args.out}: {status!r}; {count_color(png, (255, 0, 255))} segment-coloured pixels ({text!r})")
    return 0 if "highlighted" in status else 1


if __name__ == "__main__":
    raise SystemExit(main())
