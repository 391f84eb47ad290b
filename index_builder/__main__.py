import sys

if sys.argv[1:2] == ["evaluate-scenes"]:  # `dme evaluate-scenes` runs here (dme.commands.evaluate_scenes)
    from index_builder.evaluate_scenes import main

    raise SystemExit(main(sys.argv[2:]))

from index_builder.cli import build_index_main

raise SystemExit(build_index_main())
