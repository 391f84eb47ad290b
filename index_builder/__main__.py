from index_builder.cli import build_index_main

raise SystemExit(build_index_main())
