"""Bottom-floor helpers of the command line (imported by ``dme.commands``, ``index_builder`` and ``service``):
:mod:`dme.utils.progress` (log-friendly progress bars) and :mod:`dme.utils.cli_args` (``KEY=VALUE`` items, method
specs, the dataset options every command shares)."""
