"""The ``spd-eval`` command line.

``spd-eval [EXPERIMENT ...] [--methods SPEC ...] [--out DIR] [--seeds 0 1 2 ...]
[--n-jobs N] [--backend loky|dask] [--scheduler ADDRESS]
[--format csv markdown latex] [--no-plots] [--quick] [--quiet] [experiment options]``;
``spd-eval EXPERIMENT --help`` shows one experiment's own options, default
methods, figures and examples; ``spd-eval --methods`` lists the registered
methods; ``spd-eval bench ...`` runs the benchmark study
(:mod:`evaluation.bench.study`).

The experiments are those of :mod:`evaluation.registry` (each one's own
options come from its ``add_arguments`` hook, and are accepted only when the
experiment runs), the methods those of :mod:`methods.registry`. Every help text
is generated from the two registries. ``spd-eval --help`` imports the registry
of experiments only; an experiment's code, numpy, pandas and the methods are
imported when it runs (or its own help is shown).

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
or when ``--out`` holds files spd-eval did not write), 130 when interrupted
(Ctrl-C, while importing or running: one line ``spd-eval: interrupted``, no
traceback), 143 on SIGTERM. The output folder appears
only when the whole run succeeded (see :class:`evaluation.report.OutputFolder`).
"""

from __future__ import annotations

import argparse
import sys
import textwrap
import time
import traceback
from collections.abc import Sequence
from typing import Any, TextIO

from evaluation import registry
from evaluation.settings import DEFAULT_SEEDS, QUICK_SEEDS, Settings

DEFAULT_OUT = "spd-eval-results"
DEFAULT_FORMATS = ("csv", "markdown")
#: What the experiments' option groups and the shared options are called in the help.
COMMON_OPTIONS = "options of every experiment"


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


class _Version(argparse.Action):
    """``--version``, importing the package's version only when asked."""

    def __init__(self, option_strings: Sequence[str], dest: str = argparse.SUPPRESS,
                 default: Any = argparse.SUPPRESS, help: str | None = None) -> None:
        super().__init__(option_strings, dest, nargs=0, default=default, help=help)

    def __call__(self, parser: argparse.ArgumentParser, namespace: Any, values: Any,
                 option_string: str | None = None) -> None:
        from spd_envs import __version__

        sys.stdout.write(f"spd-eval {__version__}\n")
        parser.exit()


def _add_common(parser: Any, *, methods_help: str, version: bool = True) -> None:
    """The options every experiment shares, added to ``parser`` (or an argument group)."""
    if version:
        parser.add_argument("-h", "--help", action="help",
                            help="show this help and exit (spd-eval EXPERIMENT --help: "
                            "the experiment's own)")
        parser.add_argument("--version", action=_Version, help="show the version and exit")
    parser.add_argument(
        "--out", default=DEFAULT_OUT, metavar="DIR",
        help="output folder, created, or replaced if it holds an earlier spd-eval run "
        "whose run.json lists every file in it (otherwise refused, nothing removed; "
        f"default: {DEFAULT_OUT})",
    )
    parser.add_argument(
        "--seeds", nargs="+", type=_seed, metavar="SEED",
        help="seeds; each trial draws its own stream from numpy.random.SeedSequence "
        f"(default: {' '.join(map(str, DEFAULT_SEEDS))}, with --quick: "
        f"{' '.join(map(str, QUICK_SEEDS))})",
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
                        help="fewer seeds, repeats and cases: seconds to minutes, for a first "
                        "look and for tests")
    parser.add_argument("--quiet", action="store_true",
                        help="no progress on stderr (by default a bar on a terminal, "
                        "otherwise a line every 5 s: what runs, how far, the time left)")
    parser.add_argument("--methods", nargs="*", metavar="SPEC", help=methods_help)


class _UsageError(Exception):
    pass


class _FirstPass(argparse.ArgumentParser):
    """Finds the experiments named on a command line, before their options are known."""

    def error(self, message: str) -> Any:
        raise _UsageError(message)


def _named(argv: Sequence[str]) -> list[str]:
    """The registered experiments (and ``all``) named in ``argv``, in order."""
    first = _FirstPass(prog="spd-eval", add_help=False)
    first.add_argument("experiments", nargs="*")
    _add_common(first, methods_help="", version=False)
    try:
        names = first.parse_known_args(list(argv))[0].experiments
    except _UsageError:  # the real parser reports it
        names = list(argv)
    known = registry.experiments()
    return [n for n in names if n in known or n == "all"]


def _chosen(names: Sequence[str]) -> list[str]:
    """The experiments ``names`` run, in registration order (none or ``all``: those
    registered with ``in_all``, then the others named)."""
    known = registry.experiments()
    chosen = [n for n in names if n in known]
    if not chosen or "all" in names:
        chosen += [n for n, e in known.items() if e.in_all]
    return [n for n in known if n in chosen]


def _wrapped(text: str) -> str:
    return textwrap.fill(text, 79, subsequent_indent="    ", break_on_hyphens=False)


def _specs_text(specs: Sequence[str]) -> str:
    return " ".join(specs) if specs else "(none)"


def _describe(entry: registry.Experiment) -> str:
    """What ``spd-eval NAME --help`` says above the options, from the registry."""
    lines = [textwrap.fill(entry.help, 79), ""]
    default = entry.methods_for(Settings.default())
    if default is not None:
        quick = entry.methods_for(Settings.quick(), quick=True)
        lines.append(_wrapped(f"default methods: {_specs_text(default)}"))
        if quick != default:
            lines.append(_wrapped(f"  with --quick: {_specs_text(quick)}"))
        lines.append("  (--methods SPEC ... replaces them; spd-eval --methods lists every method)")
    if entry.figure_stems:
        lines.append(_wrapped("figures (extra plot; --no-plots skips them): "
                              + ", ".join(f"{stem}.png" for stem in entry.figure_stems)))
    lines.append("run by spd-eval with no experiment: " + ("yes" if entry.in_all else "no"))
    examples = entry.examples or (f"spd-eval {entry.name} --quick --out {entry.name}-quick",)
    lines += ["", "examples:", *(textwrap.fill(e, 79, initial_indent="  ",
                                               subsequent_indent="      ",
                                               break_on_hyphens=False, break_long_words=False)
                                 for e in examples)]
    return "\n".join(lines)


def _top_description(known: dict[str, registry.Experiment]) -> str:
    width = max(map(len, [*known, "bench"]), default=0) + 2
    rows = "\n".join(
        textwrap.fill(e.help, 79, initial_indent=f"  {k:<{width}}",
                      subsequent_indent=" " * (width + 2))
        for k, e in known.items()
    )
    in_all = ", ".join(k for k, e in known.items() if e.in_all)
    return (
        "Run the experiments of 'Geometry-aware Dynamic Movement Primitives'\n"
        "(Abu-Dakka & Kyrki, ICRA 2020) and write tables and figures.\n\n"
        "experiments (spd-eval EXPERIMENT --help: its options, default methods, figures\n"
        f"and examples):\n{rows}\n  {'all':<{width}}{in_all} (the default)\n"
        f"  {'bench':<{width}}timings and scaling study, alone (spd-eval bench --help)\n\n"
        "methods: spd-eval --methods lists the registered methods and their specs.\n\n"
        "examples:\n"
        "  spd-eval --quick --out quick            the default experiments in seconds\n"
        "  spd-eval compare --methods spd-dmp gmr-4 --seeds 0 1\n"
        "  spd-eval lasa rlasa --n-jobs 2 --quiet   two experiments, one output folder"
    )


def build_parser(experiments: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The argument parser of ``spd-eval`` for the experiments named on its command line.

    Parameters
    ----------
    experiments : sequence of str, optional
        The experiment names (and ``all``) of the command line. None or ``all``
        alone: the options of the experiments ``spd-eval`` runs by default
        (those registered with ``in_all``) and the top-level help, which lists
        every experiment; one or more names: the options of those experiments,
        and a help made of each one's description, default methods, figures and
        examples (generated from :mod:`evaluation.registry`).
    """
    known = registry.experiments()
    named = [n for n in (experiments or ()) if n in known]
    chosen = _chosen(experiments or ())
    if named:
        description = "\n\n".join(
            ("" if len(named) == 1 else f"{name}:\n") + _describe(known[name])
            for name in named
        )
        parser = argparse.ArgumentParser(
            prog="spd-eval", add_help=False, formatter_class=argparse.RawDescriptionHelpFormatter,
            usage=f"spd-eval {' '.join(named)} [options]", description=description,
            epilog="spd-eval --help lists every experiment.",
        )
        methods_help = (
            "methods to compare, as registered names or name-<int> specs (gmr-4 = gmr with "
            f"4 states); default: {default_methods_text(experiments=named)}. Without SPEC: "
            "list the registered methods and exit"
        )
    else:
        parser = argparse.ArgumentParser(
            prog="spd-eval", add_help=False, formatter_class=argparse.RawDescriptionHelpFormatter,
            usage="spd-eval [EXPERIMENT ...] [options]\n"
            "       spd-eval EXPERIMENT --help\n       spd-eval --methods\n"
            "       spd-eval bench [--help]",
            description=_top_description(known),
            epilog=textwrap.fill(
                "Writes, under --out: tidy CSV tables (one row per method x setting x seed, "
                "and per sample), the summary tables in the --format formats, PNG figures, "
                "and run.json (versions, seeds, settings, machine). The folder appears only "
                "when the run is complete. Summary tables go to stdout, progress to stderr "
                "(a bar on a terminal, a line every 5 s in a log; --quiet silences it).", 79
            ),
        )
        methods_help = (
            "methods every chosen experiment compares, as registered names or name-<int> "
            "specs (gmr-4 = gmr with 4 states); default: each experiment's own set (spd-eval "
            "EXPERIMENT --help shows it). Without SPEC: list the registered methods and exit"
        )
    parser.add_argument(
        "experiments", nargs="*", metavar="EXPERIMENT",
        help=argparse.SUPPRESS if named else
        f"experiments to run: {', '.join(known)} or all (default: all)",
    )
    for name in chosen if experiments is not None else known:
        hook = known[name].add_arguments
        if hook is not None:
            group = parser.add_argument_group(f"{name} options")
            hook(group)
            _show_defaults(group)
    _add_common(parser.add_argument_group(COMMON_OPTIONS if named else "options"),
                methods_help=methods_help)
    return parser


def _show_defaults(group: Any) -> None:
    """Append its default to the help of each option whose help does not state one."""
    for action in group._group_actions:
        default = action.default
        if action.help in (None, argparse.SUPPRESS) or "default" in action.help:
            continue
        if default is None or default is argparse.SUPPRESS or default is False:
            continue
        shown = " ".join(map(str, default)) if isinstance(default, (list, tuple)) else default
        action.help += f" (default: {shown})"


def _experiments(parser: argparse.ArgumentParser, names: Sequence[str]) -> list[str]:
    known = registry.experiments()
    unknown = [n for n in names if n not in known and n != "all"]
    if unknown:
        parser.error(
            f"unknown experiment(s) {', '.join(map(repr, unknown))}; "
            f"choose from {', '.join(known)} or all"
        )
    return _chosen(names)


def default_methods_text(settings: Settings | None = None,
                         experiments: Sequence[str] | None = None) -> str:
    """Each registered experiment's default methods (or those of ``experiments``), as
    the ``--methods`` help shows them."""
    settings = settings or Settings.default()
    parts = []
    for name, entry in registry.experiments().items():
        if experiments is not None and name not in experiments:
            continue
        specs = entry.methods_for(settings)
        if specs is not None:
            parts.append(f"{name}: {' '.join(specs)}")
    return "; ".join(parts) or "none registered"


def methods_text() -> str:
    """The registered methods as a plain-text table (``spd-eval --methods``)."""
    from methods import registry as method_registry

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
    from evaluation.report import format_table

    stdout.write(f"\n## {name}\n\n")
    if note:
        stdout.write(f"{note}\n\n")
    stdout.write(format_table(df) + "\n")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``spd-eval``; returns the exit code (2 on a usage error, 130
    when interrupted)."""
    try:
        return _main(sys.argv[1:] if argv is None else list(argv))
    except KeyboardInterrupt:  # Ctrl-C while importing or parsing: no traceback
        sys.stderr.write("spd-eval: interrupted\n")
        return 130


def _main(argv: list[str]) -> int:
    if argv[:1] == ["bench"]:  # its own options and output: evaluation.bench.study
        from evaluation.bench import study as bench_study

        return bench_study.main(argv[1:])
    try:
        parser = build_parser(_named(argv))
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    stdout, stderr = sys.stdout, sys.stderr
    if args.methods == []:
        stdout.write(methods_text())
        return 0
    from evaluation import parallel
    from evaluation.parallel import MissingExtraError
    from evaluation.report import OutputFolder
    from methods import registry as method_registry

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


def _default_methods(experiments: Sequence[str], settings: Settings,
                     quick: bool = False) -> list[str]:
    """The default methods of the experiments run, each once, in order."""
    specs: dict[str, None] = {}
    for name in experiments:
        for spec in registry.experiment(name).methods_for(settings, quick=quick) or ():
            specs.setdefault(spec)
    return list(specs)


def _check_method_params(spec: str) -> None:
    """Build ``spec`` and check its hyper-parameters before any work (``gmr-0``).

    The built-in methods check them in ``_check_params`` (called by ``fit``);
    a method without one is checked when it is fitted.
    """
    from methods import registry as method_registry

    policy = method_registry.make(spec)
    check = getattr(policy, "_check_params", None)
    if callable(check):
        try:
            check()
        except ValueError as exc:
            raise ValueError(f"{spec!r}: {exc}") from None


def _run(args: argparse.Namespace, experiments: list[str], output: Any, stdout: TextIO,
         stderr: TextIO) -> int:
    from evaluation import harness
    from evaluation.parallel import MissingExtraError
    from evaluation.plots import write_figures
    from evaluation.progress import Progress
    from evaluation.report import MANIFEST, OutputFolderError, write_manifest, write_tables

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
                    for m in (args.methods or _default_methods(experiments, settings, args.quick))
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
