import sys

if sys.argv[1:2] == ["evaluate-scenes"]:  # `dme evaluate-scenes` runs here (dme.commands.external)
    from index_builder.evaluate_scenes import main

    raise SystemExit(main(sys.argv[2:]))

if sys.argv[1:2] == ["sim-eval"]:  # `dme sim-eval` runs here (dme.commands.sim_eval)
    from index_builder.sim_eval import main as sim_eval_main

    raise SystemExit(sim_eval_main(sys.argv[2:]))

from index_builder.cli import build_index_main

raise SystemExit(build_index_main())
