"""t-SNE of the shared embedding space h3 for one fold, like the paper's figure.

    from dme.evaluation.tsne import plot_tsne
    plot_tsne(fitted_dme_method, split, "runs/tsne.png")      # the command: `dme tsne` (dme/commands/tsne.py)

Test pairs (point cloud + language) are triangles, pool trajectories circles; both are coloured by motion
type: the dataset's ground-truth motion label where it has one (synthetic), otherwise the gripper pattern of
the trajectory (for a pair: of its target demo) — the real pack has no part-category labels.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from dme.evaluation.protocol import FoldSplit


def gripper_pattern(gripper: np.ndarray) -> str:
    """'open>closed>open' style label of a trajectory's gripper-state changes."""
    names = ("open", "closed", "holding")
    runs = [int(g) for i, g in enumerate(gripper) if i == 0 or g != gripper[i - 1]]
    return ">".join(names[g] for g in runs)


def _labels(split: FoldSplit, pair_ids: Sequence[int], targets: np.ndarray) -> tuple[list[str], list[str]]:
    ds = split.dataset
    has_motion = all(ds.pair_by_id[p].motion for p in pair_ids)
    if has_motion:
        pair_labels = [str(ds.pair_by_id[p].motion) for p in pair_ids]
        traj_labels = [str(ds.pair_by_id[ds.demos[r].pair_id].motion) for r in split.pool]
    else:
        pair_labels = [gripper_pattern(ds.demos[int(t)].trajectory.gripper) for t in targets]
        traj_labels = [gripper_pattern(ds.demos[int(r)].trajectory.gripper) for r in split.pool]
    return pair_labels, traj_labels


def embed_split(method: object, split: FoldSplit, pair_ids: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """h3 of the pairs and of the pool trajectories under a fitted DME method."""
    import torch

    from dme.model.data import pair_inputs_for
    from dme.model.inputs import demo_encodings

    t = method.trained  # type: ignore[attr-defined]
    pc, bow = pair_inputs_for(split, list(pair_ids), t.vocab, t.norm, t.config.train.use_scene, t.config.model.language)
    traj = torch.from_numpy(t.norm.traj(demo_encodings(split.dataset)[np.asarray(split.pool, np.int64)]))
    t.network.eval()
    with torch.no_grad():
        return t.network.embed_pl(pc, bow).numpy(), t.network.embed_traj(traj).numpy()


def plot_tsne(method: object, split: FoldSplit, path: str | Path, seed: int = 0) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from sklearn.manifold import TSNE

    pairs = list(split.test_pairs)
    e_pairs, e_traj = embed_split(method, split, pairs)
    pair_labels, traj_labels = _labels(split, pairs, split.test_targets)
    # Similarity is a dot product; directions carry the match, so t-SNE runs on cosine distance.
    emb = np.concatenate([e_pairs, e_traj]).astype(np.float64)
    xy = TSNE(n_components=2, random_state=seed, init="pca", perplexity=30, metric="cosine").fit_transform(emb)
    kinds = sorted(set(pair_labels) | set(traj_labels))
    cmap = plt.get_cmap("tab20", max(len(kinds), 1))
    colour = {k: cmap(i) for i, k in enumerate(kinds)}
    fig, ax = plt.subplots(figsize=(9, 7))
    n = len(pairs)
    for k in kinds:
        ti = [i for i, lab in enumerate(traj_labels) if lab == k]
        pi = [i for i, lab in enumerate(pair_labels) if lab == k]
        if ti:
            tx = xy[n + np.array(ti)]
            ax.scatter(tx[:, 0], tx[:, 1], s=12, marker="o", color=colour[k], alpha=0.5, label=None if pi else k)
        if pi:
            ax.scatter(xy[pi, 0], xy[pi, 1], s=60, marker="^", color=colour[k], edgecolor="k", lw=0.5, label=k)
    ax.set_title(f"t-SNE of h3 — {split.dataset.name}, fold {split.fold}: test pairs (▲) and pool trajectories (●)")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.legend(fontsize=7, ncol=2, loc="best", markerscale=0.8)
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out
