from tipguard.cli import main

raise SystemExit(main())
