"""``regrow``: the command line. Every command talks to the server over the HTTP API.

    regrow up [PRESET|SPEC_FILE]      server + local workers + the experiment, with progress
    regrow serve                      the server (settings from REGROW_* variables)
    regrow worker --server URL        a worker (see regrow worker --help)
    regrow submit PRESET|SPEC_FILE    submit an experiment
    regrow status [EXPERIMENT]        experiments, or one experiment's runs and outcome
    regrow cancel EXPERIMENT          cancel an experiment's runs (--run N: one run)
    regrow logs pull EXPERIMENT --out DIR    download every run's MCAP log
    regrow report EXPERIMENT --out DIR       figures, curves (CSV) and a summary (--logs DIR:
                                             from pulled MCAP logs instead of the server;
                                             --regions [VARIANT:SEED]: the paper's Fig. 2)
    regrow presets                    the bundled experiment presets
    regrow envs                       the environments registered here (and broken plugins)
    regrow envs --check NAME          the paper's assumptions about a task, checked in seconds
    regrow trainers                   the trainers a spec's "learner" may name

Server URL and token come from --server / --token or REGROW_SERVER / REGROW_TOKEN.
Subcommands import their component lazily: a worker machine needs only the worker's
dependencies, a server machine only the server's.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from regrow.client import CliError, UserClient
from regrow.progress import Bar, format_table

if TYPE_CHECKING:
    from regrow.regions import Regions

DEFAULT_SERVER = "http://127.0.0.1:8000"


def _client(args: argparse.Namespace) -> UserClient:
    return UserClient(args.server, args.token)


def _load(target: str):
    from pydantic import ValidationError

    from regrow.core.presets import load_spec
    try:
        return load_spec(target)
    except FileNotFoundError as e:
        raise CliError(str(e)) from None
    except ValueError as e:
        if isinstance(e, ValidationError):
            raise CliError(f"{target}: invalid experiment spec:\n{_field_errors(e)}") from None
        raise CliError(str(e)) from None


def _field_errors(e) -> str:
    """A pydantic ValidationError as one indented line per field: ``  loc.path: message``."""
    return "\n".join(f"  {'.'.join(str(p) for p in err['loc'])}: {err['msg']}"
                     for err in e.errors())


def cmd_submit(args: argparse.Namespace) -> int:
    spec = _load(args.spec)
    if args.sweep:
        spec = _swept(spec, args)
    exp = _client(args).submit(spec.model_dump(mode="json"))
    print(f"submitted experiment {exp['id']} '{exp['name']}': {exp['runs']} runs "
          f"({len(spec.variants)} variants x {len(spec.seeds)} seeds)")
    print(f"page: {args.server.rstrip('/')}/#/experiments/{exp['id']}")
    return 0


def _swept(spec, args: argparse.Namespace):
    """The spec with ``--sweep``s expanded into variants (``core/sweep.py``)."""
    from pydantic import ValidationError

    from regrow.core.spec import ExperimentSpec
    from regrow.core.sweep import SweepError, parse_sweep, sweep
    try:
        pairs = [parse_sweep(a) for a in args.sweep]
        keys = [k for k, _ in pairs]
        if len(set(keys)) != len(keys):
            raise SweepError(f"a key is swept twice: {', '.join(keys)}")
        names = args.sweep_variants.split(",") if args.sweep_variants else None
        data = sweep(spec.model_dump(mode="json"), dict(pairs), names)
    except SweepError as e:
        raise CliError(f"--sweep: {e}") from None
    except ValidationError as e:
        raise CliError(f"--sweep: a swept value is not valid:\n{_field_errors(e)}") from None
    swept = ExperimentSpec.model_validate(data)
    print(f"--sweep: {len(spec.variants)} variants became {len(swept.variants)}: "
          + ", ".join(v.name for v in swept.variants))
    return swept


def cmd_status(args: argparse.Namespace) -> int:
    c = _client(args)
    if args.experiment is None:
        exps = c.experiments()
        if not exps:
            print("no experiments yet: `regrow submit demo` submits one")
            return 0
        rows = [[e["id"], e["name"][:40], e["env"], e["goal_mode"],
                 " ".join(f"{k} {v}" for k, v in e["counts"].items() if v),
                 f"{100 * e['progress']:.0f}%"] for e in exps]
        print(format_table(["id", "name", "env", "goals", "runs", "progress"], rows))
        return 0
    exp = c.experiment(args.experiment)
    runs = c.runs(args.experiment)
    spec = exp.get("spec") or {}  # null for a stored spec the server cannot read
    print(f"experiment {exp['id']} '{exp['name']}': {exp['env']}, {exp['goal_mode']}-goal, "
          f"{spec.get('learner', 'trpo').upper()}, {100 * exp['progress']:.0f}% done")
    from regrow.core.overrides import describe
    for v in spec.get("variants", []):
        if settings := describe(v.get("overrides")):
            print(f"  {v['name']}: {settings}")
    rows = [[r["id"], r["variant"], r["seed"], r["state"], r["attempt"],
             f"{r['iteration']}/{r['iterations']}",
             (r.get("worker") or "") if r["state"] == "running" else "",
             (r["error"] or "").strip().split("\n")[-1][:50]]
            for r in runs]
    print(format_table(["run", "variant", "seed", "state", "attempt", "iteration", "worker",
                        "error"], rows))
    errors: dict[str, list[str]] = {}  # each failure's last line in full, once
    for r in runs:
        if r["state"] == "failed" and r["error"]:
            errors.setdefault(r["error"].strip().split("\n")[-1], []).append(str(r["id"]))
    for message, ids in errors.items():
        print(f"\nrun{'s' * (len(ids) > 1)} {', '.join(ids)} failed: {message}")
    if skipped := _videos_skipped(c, exp["id"]):
        print(f"\nno evaluation video: {exp['env']} does not render, so the runs of "
              f"{', '.join(skipped)} skipped it (eval/video_skipped)")
    from regrow import report
    text = report.outcome(c, runs)
    if text is not None:
        print(f"\n{text}")
    return 0


def _videos_skipped(c: UserClient, experiment_id: int) -> list[str]:
    """The variants whose runs recorded ``eval/video_skipped``: their task does not render."""
    from regrow.core.records import VIDEO_SKIPPED
    curves = c.curves(experiment_id, VIDEO_SKIPPED).get(VIDEO_SKIPPED, {})
    return [v for v, curve in curves.items() if curve["iteration"]]


def cmd_cancel(args: argparse.Namespace) -> int:
    c = _client(args)
    if args.run is not None:
        r = c.cancel_run(args.run)
        print(f"run {r['id']} is {r['state']}")
        return 0
    exp = c.cancel(args.experiment)
    print(f"experiment {exp['id']}: {exp['counts']['cancelled']} runs cancelled")
    return 0


def cmd_logs(args: argparse.Namespace) -> int:
    c = _client(args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    runs = [r for r in c.runs(args.experiment) if r["log_parts"] > 0]
    if not runs:
        print(f"experiment {args.experiment} has no logs yet")
        return 0
    total = 0
    for k, r in enumerate(runs, start=1):
        name = f"run{r['id']}-{r['variant'].replace(' ', '_')}-seed{r['seed']}.mcap"
        bar = Bar(f"[{k}/{len(runs)}] {name}", width=30)
        size = c.download_log(r["id"], out / name, progress=bar.update)
        bar.finish(f"{size / 1e6:.1f} MB")
        total += size
    print(f"{len(runs)} logs, {total / 1e6:.1f} MB in {out}")
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from regrow import report
    report._pyplot()  # fail before fetching anything when matplotlib is missing
    if args.logs:
        logs = Path(args.logs)
        if not logs.is_dir():
            raise CliError(f"--logs {logs}: no such directory")
        title, runs = report.from_logs(logs)
    elif args.experiment is None:
        raise CliError("give an EXPERIMENT id, or --logs DIR")
    else:
        title, runs = report.from_api(_client(args), args.experiment)
    # The region's frames first: a bad --regions fails before the figures and the
    # bootstrap's half minute, not after them.
    frames = _region_frames(args) if args.regions else None
    out = Path(args.out) if args.out else Path(f"report-{args.experiment or 'logs'}")
    written = report.write_report(out, title, runs, args.threshold)
    variants = report.variants_of(runs)
    if frames is not None:
        from regrow import regions
        written += regions.write_regions(out, frames)
        drawn = regions.write_failures(out, frames)
        if not drawn:
            print("no run of that seed has a per-pair evaluation (logged before per-pair "
                  "outcomes existed): no failures.png", file=sys.stderr)
        written += drawn
    print(f"{len(runs)} runs of {len(variants)} variants ({', '.join(variants)}): "
          f"{len(written)} files in {out}")
    return 0


def _region_frames(args: argparse.Namespace) -> Regions:
    """``--regions``' run and snapshots (``regions.Regions``), read and checked."""
    from regrow import regions
    wanted = None
    if args.region_iterations:
        try:
            wanted = [int(i) for i in args.region_iterations.split(",")]
        except ValueError:
            raise CliError(f"--region-iterations {args.region_iterations!r}: give iterations "
                           "separated by commas, e.g. 5,60,120,240") from None
    if args.logs:
        return regions.from_logs(Path(args.logs), args.regions, wanted)
    return regions.from_api(_client(args), args.experiment, args.regions, wanted)


def _iteration_steps(spec: Any) -> str:
    """One iteration's env steps: regrow's learners collect ``rollout.batch_size``; another
    trainer's settings say theirs (``steps_per_iteration``, as SB3's do), or its registry
    entry says what it is."""
    from regrow.core.trainers import BUILT_IN, TrainerUnavailable, lookup
    if spec.learner in BUILT_IN:
        return f"{spec.rollout.batch_size:,}"
    try:
        info = lookup(spec.learner).info()
        steps = getattr(info.settings.model_validate(spec.trainer), "steps_per_iteration", None)
    except (TrainerUnavailable, ValueError) as e:   # not installed here: say so, go on
        return f"(unknown here: {e})"
    return f"{steps:,}" if isinstance(steps, int) else info.steps_per_iteration


def cmd_presets(args: argparse.Namespace) -> int:
    from regrow.core.presets import is_record, load_spec, preset_names
    groups = (("The paper's experiments and the demo, with today's best-known settings "
               "(regrow up NAME):", False),
              ("Frozen records: each runs exactly as the reproduction or study it records "
               "ran (docs/REPRODUCTION.md, docs/algorithm.md):", True))
    for title, records in groups:
        print(title)
        for name in (n for n in preset_names() if is_record(n) == records):
            spec = load_spec(name)
            print(f"  {name}: {spec.name}")
            print(f"      {spec.env}, {spec.goal_mode}-goal, {len(spec.variants)} variants "
                  f"({', '.join(v.name for v in spec.variants)}) x {len(spec.seeds)} seeds, "
                  f"{spec.iterations} iterations of {_iteration_steps(spec)} env steps")
            print(f"      {spec.description}")
        print()
    return 0


def cmd_envs(args: argparse.Namespace) -> int:
    """Every environment registered on this machine, built once to read its dimensions;
    with ``--check NAME``, that task's checks (``core/task_check.py``), exit 1 on a FAIL."""
    if args.check is not None:
        return _check_env(args)
    from regrow.core.envs import registry
    regs = list(registry.discover().values()) + registry.broken()
    rows, failed = [], []
    for d in map(registry.describe, sorted(regs, key=lambda r: (r.name, r.package))):
        if d["error"]:
            failed.append(d)
            continue
        rows.append([d["name"], d["package"], d["state_dim"], d["obs_dim"], d["goal_dim"],
                     d["action_dim"], f"{d['epsilon']:g}", d["horizon"],
                     "yes" if d["renders"] else "no"])
    print(format_table(["name", "from", "state", "obs", "goal", "action", "epsilon",
                        "horizon", "video"], rows))
    for d in failed:
        print(f"\n{d['name']} ({d['package']}) cannot be used here: {d['error']}")
    return 0


def cmd_trainers(args: argparse.Namespace) -> int:
    """Every trainer registered here, with what one iteration is and its settings (the
    ``trainer`` section its settings model takes); the info modules only are loaded."""
    from regrow.core import trainers
    rows, failed = [], []
    for name in trainers.names():
        reg = trainers.lookup(name)
        try:
            info = reg.info()
        except trainers.TrainerUnavailable as e:
            failed.append(str(e))
            continue
        fields = ", ".join(info.settings.model_fields) or "-"
        rows.append([name, reg.package, info.steps_per_iteration, fields])
    print(format_table(["name", "from", "an iteration is", "trainer settings"], rows))
    for message in failed:
        print(f"\n{message}")
    return 0


def _check_env(args: argparse.Namespace) -> int:
    from regrow.core.envs import EnvironmentUnavailable, UnknownEnvironment, make_env
    from regrow.core.envs.arguments import KwargsProblem, check_arguments
    from regrow.core.envs.registry import lookup
    from regrow.core.task_check import check_task
    try:
        kwargs = json.loads(args.kwargs)
    except json.JSONDecodeError as e:
        raise CliError(f"--kwargs is not JSON: {e}") from None
    if not isinstance(kwargs, dict):
        raise CliError("--kwargs must be a JSON object, e.g. '{\"epsilon\": 0.02}'")
    try:
        check_arguments(lookup(args.check).factory(), kwargs)
        env = make_env(args.check, **kwargs)
    except (UnknownEnvironment, EnvironmentUnavailable, KwargsProblem, TypeError,
            ValueError) as e:
        raise CliError(f"cannot build {args.check}: {e}") from None
    print(f"{args.check} {json.dumps(kwargs) if kwargs else ''}".rstrip() + ":")
    t0 = time.perf_counter()
    try:
        checks = check_task(env, pairs=args.pairs)
    finally:
        env.close()
    for c in checks:
        print(f"  {c.line()}")
    failed = sum(c.verdict == "FAIL" for c in checks)
    print(f"{len(checks)} checks in {time.perf_counter() - t0:.1f} s: "
          + (f"{failed} failed" if failed else "none failed"))
    return 1 if failed else 0


def cmd_up(args: argparse.Namespace) -> int:
    require_extra("up", "server,worker", "fastapi", "sqlalchemy", "uvicorn", "torch",
                  "threadpoolctl", "PIL")
    from regrow.up import up
    return up(args, _load(args.spec))


def require_extra(command: str, extra: str, *modules: str) -> None:
    """Exit 1 with the install line when a command's extra is not installed."""
    missing = [m for m in modules if importlib.util.find_spec(m) is None]
    if missing:
        print(f"regrow {command}: needs {', '.join(missing)}, which the {extra!r} extra "
              f"installs: pip install 'regrow[{extra}]'", file=sys.stderr)
        raise SystemExit(1)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="regrow", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    def remote(sp: argparse.ArgumentParser) -> None:
        sp.add_argument("--server", default=os.environ.get("REGROW_SERVER", DEFAULT_SERVER),
                        help="server URL (default $REGROW_SERVER or %(default)s)")
        sp.add_argument("--token", default=os.environ.get("REGROW_TOKEN"),
                        help="bearer token for writes (default $REGROW_TOKEN)")

    sub.add_parser("serve", help="run the server", add_help=False)
    sub.add_parser("worker", help="run workers", add_help=False)
    sp = sub.add_parser("submit", help="submit an experiment")
    sp.add_argument("spec", help="a preset name or a spec file (JSON)")
    sp.add_argument("--sweep", action="append", default=[], metavar="KEY=V1,V2,...",
                    help="sweep a setting (e.g. curriculum.R_pref=0.5,0.7,0.9): each swept "
                         "variant becomes one variant per value; several --sweep give their "
                         "product")
    sp.add_argument("--sweep-variants", metavar="NAME,...",
                    help="the variants to sweep (default: every region variant)")
    remote(sp)
    sp.set_defaults(func=cmd_submit)
    sp = sub.add_parser("status", help="experiments, or one experiment's runs and outcome")
    sp.add_argument("experiment", nargs="?", type=int)
    remote(sp)
    sp.set_defaults(func=cmd_status)
    sp = sub.add_parser("cancel", help="cancel an experiment (or --run one run)")
    sp.add_argument("experiment", nargs="?", type=int)
    sp.add_argument("--run", type=int)
    remote(sp)
    sp.set_defaults(func=cmd_cancel)
    sp = sub.add_parser("logs", help="download MCAP logs")
    logs = sp.add_subparsers(dest="logs_command", metavar="pull")
    pull = logs.add_parser("pull", help="download every run's MCAP log of an experiment")
    pull.add_argument("experiment", type=int)
    pull.add_argument("--out", required=True, help="directory to write the logs into")
    remote(pull)
    pull.set_defaults(func=cmd_logs)
    sp = sub.add_parser("report", help="an experiment's figures, curves and summary")
    sp.add_argument("experiment", nargs="?", type=int)
    sp.add_argument("--out", help="directory to write into (default report-EXPERIMENT)")
    sp.add_argument("--logs", help="read pulled MCAP logs from this directory instead")
    sp.add_argument("--threshold", type=float, default=0.5,
                    help="the summary's 'env steps to reach' level (default %(default)s)")
    sp.add_argument("--regions", nargs="?", const="adaptive:0", metavar="VARIANT:SEED",
                    help="also draw that run's region at 4 iterations, the paper's Fig. 2 "
                         "(regions.png/.svg; default adaptive:0), and where each variant of "
                         "that seed fails at its last evaluation (failures.png/.svg)")
    sp.add_argument("--region-iterations", metavar="I,J,...",
                    help="the iterations --regions draws (default: the first and last "
                         "snapshots and two between)")
    remote(sp)
    sp.set_defaults(func=cmd_report)
    sp = sub.add_parser("envs", help="the environments registered on this machine")
    sp.add_argument("--check", metavar="NAME", help="check one task's assumptions instead")
    sp.add_argument("--kwargs", default="{}", help="with --check: the task's keyword "
                    "arguments, as JSON (a spec's env_kwargs)")
    sp.add_argument("--pairs", type=int, default=200, help="with --check: uniform pairs "
                    "the random policy plays")
    sp.set_defaults(func=cmd_envs)
    sp = sub.add_parser("trainers", help="the trainers registered on this machine")
    sp.set_defaults(func=cmd_trainers)
    sp = sub.add_parser("presets", help="list the bundled experiment presets")
    sp.set_defaults(func=cmd_presets)
    sp = sub.add_parser("up", help="server + local workers + an experiment, with progress")
    sp.add_argument("spec", nargs="?", default="demo",
                    help="a preset name or a spec file (default: demo)")
    sp.add_argument("--port", type=int, default=int(os.environ.get("REGROW_PORT", 8000)),
                    help="the server's port on 127.0.0.1 (default $REGROW_PORT or %(default)s)")
    sp.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                    help="local worker processes (default: one per core)")
    sp.add_argument("--dir", default=".", help="where the database and data live (default .)")
    sp.add_argument("--exit-when-done", action="store_true",
                    help="stop the server when the experiment is done (default: keep serving "
                         "the page until Ctrl-C)")
    sp.set_defaults(func=cmd_up)
    return p


def main(argv: list[str] | None = None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "serve":
        require_extra("serve", "server", "fastapi", "sqlalchemy", "uvicorn")
        from regrow.server.__main__ import main as serve
        serve(argv[1:])
        return
    if argv and argv[0] == "worker":
        require_extra("worker", "worker", "torch", "threadpoolctl", "PIL")
        from regrow.worker.main import main as work
        raise SystemExit(work(argv[1:]))
    args = parser().parse_args(argv)
    if not getattr(args, "func", None):  # no command: a usage error, as argparse's own
        parser().print_help(sys.stderr)
        raise SystemExit(2)
    if args.command == "cancel" and args.experiment is None and args.run is None:
        print("regrow cancel: give an EXPERIMENT id or --run RUN", file=sys.stderr)
        raise SystemExit(2)
    try:
        raise SystemExit(args.func(args))
    except CliError as e:
        print(f"regrow {args.command}: {e}", file=sys.stderr)
        raise SystemExit(1) from None


if __name__ == "__main__":
    main()
