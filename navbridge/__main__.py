from navbridge.cli import main

raise SystemExit(main())
