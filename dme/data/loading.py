"""One interface over the three datasets: the real pack, the original Robobarista layout, the synthetic default.

    from dme.data import load_dataset
    ds = load_dataset("synthetic")                 # embedded default, no files needed
    ds = load_dataset("household")                 # embedded household world (drawers, doors, taps, ...)
    ds = load_dataset("robobarista-derived")       # ../shared/data/robobarista-derived (or path=...)
    ds = load_dataset("robobarista", path="/data/robobarista_dataset/dataset")
    ds = load_dataset("user-library", path="my_library")   # a user's demonstrations (docs/library-format.md)

Each loader imports :class:`~dme.data.dataset.Dataset`; this module imports the loaders (lazily: the synthetic
generator and the file loaders load only when asked for).
"""

from __future__ import annotations

from dme.data.dataset import Dataset
from dme.data.types import DataError

DATASET_NAMES = ("synthetic", "household", "robobarista-derived", "robobarista", "user-library")


def load_dataset(name: str, path: str | None = None, **options: object) -> Dataset:
    """Load a dataset by name. ``path`` overrides the default location; ``options`` go to the loader
    (for ``synthetic`` and ``household``: :class:`dme.data.synthetic.SyntheticConfig` fields such as ``seed`` or
    ``n_objects``)."""
    if name in ("synthetic", "household"):
        from dme.data.synthetic import SyntheticConfig, generate

        if "world" in options:
            raise DataError(
                f"dataset {name!r}: the world is given by the dataset name; drop world={options['world']!r}"
            )
        return generate(SyntheticConfig(**options, world="robobarista" if name == "synthetic" else "household"))  # type: ignore[arg-type]
    if name == "robobarista-derived":
        from dme.data.robobarista_derived import load_robobarista_derived

        return load_robobarista_derived(path, **options)  # type: ignore[arg-type]
    if name == "robobarista":
        from dme.data.robobarista_layout import load_robobarista_layout

        if path is None:
            raise DataError("dataset 'robobarista' needs --data-path pointing at robobarista_dataset/dataset")
        return load_robobarista_layout(path, **options)  # type: ignore[arg-type]
    if name == "user-library":  # a user's own demonstrations (docs/library-format.md)
        from dme.data.user_library import load_user_library

        return load_user_library(path, **options)  # type: ignore[arg-type]
    raise DataError(f"unknown dataset {name!r}; choose one of {', '.join(DATASET_NAMES)}")
