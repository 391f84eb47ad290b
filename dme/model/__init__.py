"""The DME model: network, training, variants, the Sung et al. 2015-style baseline and checkpoints.

Entry points: :func:`dme.model.method.make_method` (harness), :func:`dme.model.train.fit_dme` (``dme train``),
:func:`dme.model.checkpoint.save_checkpoint` / :func:`dme.model.checkpoint.load_checkpoint` (service).
"""
