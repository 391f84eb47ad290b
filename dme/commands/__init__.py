"""The ``dme`` commands, on top of the core: one module per command, each with ``add_parser(subparsers)`` and
``run(args) -> int``; :mod:`dme.cli` lists them. Nothing in the core imports this package (see
``scripts/import_graph.py``). A command module imports its heavy dependencies inside ``run`` so ``dme --help``
stays fast."""
