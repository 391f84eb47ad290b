"""From a raw scene to the right part (docs/method.md §3 "Multiple segmentations", "Segment ranking").

* :mod:`.io` — point-cloud IO (PLY/PCD/XYZ/npy/raw) and validation with user-facing errors (no Open3D import);
* :mod:`.candidates` — Difference-of-Normals over-segmentation into part candidates (Open3D);
* :mod:`.frames` — the part frame of a candidate (matches the synthetic generator's convention);
* :mod:`.scoring` — ψ = ψ_feat · (ψ_pc + ψ_lang), ranking and manuals, over :mod:`.segment_database` (the
  training segments, npz storage), built by :mod:`.training_segments` from :mod:`.grid_features`,
  :mod:`.instruction_features` and :mod:`.scene_features`; :mod:`.ranking` names them all in one place;
* :mod:`.multiple` — multiple segmentations for training (extra pairs, candidate point sets);
* :mod:`.scenes`, :mod:`.evaluate` — candidates of labelled scenes, the Table-II report;
* :mod:`.toy` — small labelled scenes for tests and benchmarks.

Tests: ``pytest tests/segmentation``; timing: ``PYTHONPATH=. python benchmarks/bench_segmentation.py``.
"""
