from sdql.cli import main

raise SystemExit(main())
