from regrow.worker.main import main

raise SystemExit(main())
