"""``regrow``: the command line. Subcommands import their component lazily, so a worker
machine needs only the worker's dependencies and a server machine only the server's."""

from __future__ import annotations

import sys


def main(argv: list[str] | None = None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    usage = ("usage: regrow {serve,worker} [options]   "
             "(regrow COMMAND --help for its options)")
    if not argv or argv[0] in ("-h", "--help"):
        print(usage)
        return
    command, rest = argv[0], argv[1:]
    if command == "serve":
        from server.__main__ import main as serve

        serve(rest)
    elif command == "worker":
        from worker.main import main as work

        raise SystemExit(work(rest))
    else:
        print(f"regrow: unknown command {command!r}\n{usage}", file=sys.stderr)
        raise SystemExit(2)


if __name__ == "__main__":
    main()
