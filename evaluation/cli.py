"""The ``spd-eval`` command line.

``spd-eval [EXPERIMENT ...] [--methods SPEC ...] [--out DIR] [--seeds 0 1 2 ...]
[--n-jobs N] [--backend loky|dask] [--scheduler ADDRESS]
[--format csv markdown latex] [--no-plots] [--quick] [experiment options]``;
``spd-eval --methods`` lists the registered methods; ``spd-eval bench ...`` runs
the benchmark study (:mod:`evaluation.bench.study`).

The experiments are those of :mod:`evaluation.registry` (each one's own
options come from its ``add_arguments`` hook), the methods those of
:mod:`methods.registry`.

Files written under ``--out`` (``<name>.csv`` always; the summaries also as
``.md`` / ``.tex`` per ``--format``):

========================  ====================================================
``reproduce``             errors of the four DMPs, one row per method x
                          setting x seed (``reproduce`` = :meth:`Policy.reproduce`,
                          ``episode`` = run in the environment)
``reproduce_per_time``    Log-Euclidean distance and JBLD divergence per sample
``reproduce_profiles``    stiffness (Mandel) and positions: demonstration,
                          reproduction, episode
``reproduce_episode``     the episodes of :func:`evaluation.run_episode`
``goal_switch``           d1 / d2 summaries, smoothness, goal reached, per seed
``goal_switch_per_time``  d1 (before the switch) and d2 (after it) per sample
``goal_switch_profiles``  stiffness profiles and the new goal
``compare``               errors of GMM/GMR (1, 4, 7, 10 states) and the four DMPs
``compare_per_time``      their errors per sample
``compare_timing``        learning and reproduction times: median, min, max, IQR
``*_summary``             means over seeds (printed)
``compare_table_i``       our times beside the paper's Table I (printed)
``fig1`` ... ``fig5``     PNG figures of the paper's Figs. 1-5
``run.json``              versions, seeds, settings, hyper-parameters, machine
========================  ====================================================

Exit codes: 0 on success, 1 when an experiment fails, 2 on a usage error
(nothing is written then; also when another run is writing the same ``--out``,
or when ``--out`` holds files spd-eval did not write), 130 when interrupted,
143 on SIGTERM. The output folder appears
only when the whole run succeeded (see :class:`evaluation.report.OutputFolder`).
"""

from __future__ import annotations

import argparse
import sys
import time
import traceback
from collections.abc import Sequence
from typing import Any, TextIO

import evaluation.experiments  # noqa: F401 - registers the built-in experiments
from evaluation import harness, parallel, registry
from evaluation.bench import study as bench_study
from evaluation.parallel import MissingExtraError
from evaluation.plots import write_figures
from evaluation.progress import Progress
from evaluation.report import (
    MANIFEST,
    OutputFolder,
    OutputFolderError,
    format_table,
    write_manifest,
    write_tables,
)
from evaluation.settings import DEFAULT_SEEDS, QUICK_SEEDS, Settings
from methods import registry as method_registry
from spd_envs import __version__

DEFAULT_OUT = "spd-eval-results"
DEFAULT_FORMATS = ("csv", "markdown")


def _nonzero_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, found {text!r}") from None
    if value == 0:
        raise argparse.ArgumentTypeError(
            "0 jobs would run nothing; use 1, 2, ... or -1 for all cores"
        )
    return value


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a non-negative integer, found {text!r}"
        ) from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"seeds must be non-negative integers, found {value}")
    return value


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``spd-eval``."""
    known = registry.experiments()
    experiments = "\n".join(f"  {k:<12} {e.help}" for k, e in known.items())
    in_all = [k for k, e in known.items() if e.in_all]
    entries = [(name, method_registry.entry(name)) for name in method_registry.available()]
    spec_of = {n: f"{n}-<{e.spec_param}>" if e.spec_param else n for n, e in entries}
    width = max(map(len, spec_of.values()), default=0)
    specs = [f"  {spec_of[n]:<{width}}  {e.label_for({})}" for n, e in entries]
    parser = argparse.ArgumentParser(
        prog="spd-eval",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=(
            "Run the experiments of 'Geometry-aware Dynamic Movement Primitives'\n"
            "(Abu-Dakka & Kyrki, ICRA 2020) and write tables and figures.\n\n"
            f"experiments:\n{experiments}\n  {'all':<12} {', '.join(in_all)} (the default)\n"
            f"  {'bench':<12} timings and scaling study, alone (spd-eval bench --help)\n\n"
            "methods (--methods SPEC ...; spd-eval --methods lists them in full):\n"
            + "\n".join(specs)
        ),
        epilog=(
            "Writes, under --out: tidy CSV tables (one row per method x setting x seed, "
            "and per sample), the summary tables in the --format formats, PNG figures, "
            "and run.json (versions, seeds, settings, machine). The folder appears only "
            "when the run is complete. "
            "Summary tables go to stdout, progress to stderr (a bar on a terminal, a line "
            "every 5 s in a log; --quiet silences it)."
        ),
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    parser.add_argument(
        "experiments", nargs="*", metavar="EXPERIMENT",
        help=f"experiments to run: {', '.join(known)} or all (default: all)",
    )
    parser.add_argument(
        "--out", default=DEFAULT_OUT, metavar="DIR",
        help="output folder, created, or replaced if it holds an earlier spd-eval run "
        "whose run.json lists every file in it (otherwise refused, nothing removed; "
        f"default: {DEFAULT_OUT})",
    )
    parser.add_argument(
        "--seeds", nargs="+", type=_seed, metavar="SEED",
        help="seeds; each trial draws its own stream from numpy.random.SeedSequence "
        "(default: 0 1 2, with --quick: 0)",
    )
    parser.add_argument(
        "--n-jobs", type=_nonzero_int, default=1, metavar="N",
        help="trials run in parallel (joblib; -1 for all cores; default: 1). "
        "Timings are always measured one job at a time",
    )
    parser.add_argument(
        "--backend", choices=("loky", "dask"), default="loky",
        help="loky: processes on this machine (default); dask: a Dask cluster through "
        "joblib's dask backend (needs the extra dask)",
    )
    parser.add_argument(
        "--scheduler", metavar="ADDRESS",
        help="address of a running Dask scheduler (tcp://host:8786) for --backend dask; "
        "default: a local cluster with --n-jobs workers on the loopback interface",
    )
    parser.add_argument(
        "--format", nargs="+", choices=("csv", "markdown", "latex"), default=list(DEFAULT_FORMATS),
        dest="formats", metavar="FORMAT",
        help="formats of the summary tables among csv, markdown, latex (default: csv "
        "markdown; markdown needs the extra report); the tidy tables are always CSV",
    )
    parser.add_argument("--no-plots", action="store_true",
                        help="do not draw the PNG figures (which need the extra plot)")
    parser.add_argument("--quick", action="store_true",
                        help="few timing repeats and one seed: a few seconds, for tests")
    parser.add_argument("--quiet", action="store_true",
                        help="no progress on stderr (by default a bar on a terminal, "
                        "otherwise a line every 5 s: what runs, how far, the time left)")
    parser.add_argument(
        "--methods", nargs="*", metavar="SPEC",
        help="methods every chosen experiment compares, as registered names or name-<int> "
        "specs (gmr-4 = gmr with 4 states); default: each experiment's own set "
        f"({default_methods_text()}). Without SPEC: list the registered methods and exit",
    )
    for name, entry in known.items():
        if entry.add_arguments is not None:
            entry.add_arguments(parser.add_argument_group(f"{name} experiment"))
    return parser


def _experiments(parser: argparse.ArgumentParser, names: Sequence[str]) -> list[str]:
    known = registry.experiments()
    unknown = [n for n in names if n not in known and n != "all"]
    if unknown:
        parser.error(
            f"unknown experiment(s) {', '.join(map(repr, unknown))}; "
            f"choose from {', '.join(known)} or all"
        )
    chosen = [n for n in names if n != "all"]
    if not names or "all" in names:
        chosen = [n for n, e in known.items() if e.in_all] + chosen
    return [n for n in known if n in chosen]


def default_methods_text(settings: Settings | None = None) -> str:
    """Each registered experiment's default methods, as the ``--methods`` help shows them."""
    settings = settings or Settings.default()
    parts = []
    for name, entry in registry.experiments().items():
        specs = entry.methods_for(settings)
        if specs is not None:
            parts.append(f"{name}: {' '.join(specs)}")
    return "; ".join(parts)


def methods_text() -> str:
    """The registered methods as a plain-text table (``spd-eval --methods``)."""
    rows = [("name", "label", "spec", "goal switching", "factory")]
    for name in method_registry.available():
        entry = method_registry.entry(name)
        spec = f"{name}-<{entry.spec_param}>" if entry.spec_param else name
        try:
            switching = "yes" if method_registry.make(name).supports_goal_switching else "no"
        except (TypeError, ValueError):
            switching = "?"
        factory = f"{entry.factory.__module__}.{getattr(entry.factory, '__qualname__', '')}"
        rows.append((name, entry.label_for({}), spec, switching, factory))
    widths = [max(len(r[k]) for r in rows) for k in range(len(rows[0]))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]
    return "registered methods (spd-eval --methods SPEC ...):\n" + "\n".join(lines) + "\n"


def _print_summary(stdout: TextIO, name: str, df: Any, note: str | None) -> None:
    stdout.write(f"\n## {name}\n\n")
    if note:
        stdout.write(f"{note}\n\n")
    stdout.write(format_table(df) + "\n")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``spd-eval``; returns the exit code (2 on a usage error)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["bench"]:  # its own options and output: evaluation.bench.study
        return bench_study.main(argv[1:])
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    stdout, stderr = sys.stdout, sys.stderr
    if args.methods == []:
        stdout.write(methods_text())
        return 0
    try:
        experiments = _experiments(parser, args.experiments)
        for spec in args.methods or ():
            if spec in registry.experiments() or spec == "all":
                parser.error(f"--methods: {spec!r} is an experiment; name the experiments "
                             "before --methods (spd-eval compare --methods spd-dmp gmr-4)")
            try:
                method_registry.parse_spec(spec)
                _check_method_params(spec)
            except ValueError as exc:
                parser.error(f"--methods: {exc}")
        if args.methods is not None and len(set(args.methods)) != len(args.methods):
            parser.error(f"--methods must be distinct; found {args.methods}")
        try:
            parallel.check_backend(args.backend, args.scheduler)
        except (ValueError, MissingExtraError) as exc:
            parser.error(str(exc))
        args.options = {}
        for name in experiments:
            hook = registry.experiment(name).options
            try:
                args.options[name] = hook(args) if hook is not None else {}
            except (ValueError, ImportError) as exc:
                parser.error(str(exc))
        seeds = args.seeds
        if seeds is not None and len(set(seeds)) != len(seeds):
            parser.error(f"--seeds must be distinct; found {seeds}")
        try:
            output = OutputFolder(args.out)
        except ValueError as exc:
            parser.error(str(exc))
    except SystemExit as exc:
        return int(exc.code or 0)
    return _run(args, experiments, output, stdout, stderr)


def _default_methods(experiments: Sequence[str], settings: Settings) -> list[str]:
    """The default methods of the experiments run, each once, in order."""
    specs: dict[str, None] = {}
    for name in experiments:
        for spec in registry.experiment(name).methods_for(settings) or ():
            specs.setdefault(spec)
    return list(specs)


def _check_method_params(spec: str) -> None:
    """Build ``spec`` and check its hyper-parameters before any work (``gmr-0``).

    The built-in methods check them in ``_check_params`` (called by ``fit``);
    a method without one is checked when it is fitted.
    """
    policy = method_registry.make(spec)
    check = getattr(policy, "_check_params", None)
    if callable(check):
        try:
            check()
        except ValueError as exc:
            raise ValueError(f"{spec!r}: {exc}") from None


def _run(args: argparse.Namespace, experiments: list[str], output: Any, stdout: TextIO,
         stderr: TextIO) -> int:
    settings = Settings.quick() if args.quick else Settings.default()
    seeds = list(args.seeds or (QUICK_SEEDS if args.quick else DEFAULT_SEEDS))
    progress = Progress(stderr, enabled=not args.quiet)
    problems: list[str] = []
    durations: dict[str, float] = {}
    files: list[str] = []
    notes: dict[str, str] = {}
    started = time.perf_counter()
    try:
        with output as folder:
            for name in experiments:
                progress.label = name
                tic = time.perf_counter()
                result = registry.run_experiment(
                    name, settings, methods=args.methods, seeds=seeds, n_jobs=args.n_jobs,
                    backend=args.backend, scheduler=args.scheduler, progress=progress,
                    **args.options[name],
                )
                written, missing = write_tables(result.tables, folder, ["csv"])
                more, missing2 = write_tables(result.summary, folder, args.formats, result.notes)
                missing += missing2
                files += [p.name for p in written + more]
                if not args.no_plots:
                    try:
                        files += [p.name for p in write_figures(
                            name, result.tables, folder, settings.ellipse_every)]
                    except MissingExtraError as exc:
                        missing.append(str(exc))
                for msg in missing:
                    if msg not in problems:
                        problems.append(msg)
                        stderr.write(f"spd-eval: {msg}\n")
                for table_name, df in result.summary.items():
                    _print_summary(stdout, table_name, df, result.notes.get(table_name))
                notes.update(result.notes)
                durations[name] = time.perf_counter() - tic
            write_manifest(
                folder / MANIFEST,
                command="spd-eval",
                experiments=experiments,
                seeds=seeds,
                seeding=(
                    "each trial: numpy.random.SeedSequence(entropy=seed, "
                    "spawn_key=(crc32(trial name),)); the demonstration of a seed: trial "
                    "name 'demonstration'"
                ),
                demonstration_seeds={s: harness.demonstration_seed(s) for s in seeds},
                demonstration=harness.demonstration(settings, seeds[0]).meta,
                methods=args.methods or "each experiment's default",
                method_params={
                    m: harness.make_policy(m, settings).get_params()
                    for m in (args.methods or _default_methods(experiments, settings))
                },
                quick=args.quick,
                settings=settings.as_dict(),
                n_jobs=args.n_jobs,
                backend=args.backend,
                scheduler=args.scheduler,
                formats=args.formats,
                plots=not args.no_plots,
                timing="measured one job at a time in the main process, never in parallel",
                notes=notes,
                files=sorted(files),
                missing_extras=problems,
                durations_s=durations,
                total_s=time.perf_counter() - started,
            )
    except OutputFolderError as exc:  # the run finished, its output could not be published
        stderr.write(f"spd-eval: {exc}\n")
        return 1
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM (report.Terminated)
        # a plain Ctrl-C is a KeyboardInterrupt with no message
        stderr.write(f"spd-eval: {str(exc) or 'interrupted'}; no output written\n")
        return getattr(exc, "exit_code", 130)
    except Exception as exc:  # noqa: BLE001 - report any failure as exit 1, output removed
        traceback.print_exc(file=stderr)
        stderr.write(f"spd-eval: {type(exc).__name__}: {exc}; no output written\n")
        return 1
    finally:
        progress.close()
    stdout.write(f"\nWrote {len(files) + 1} files to {output.out}\n")
    return 0
