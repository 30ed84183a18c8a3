"""``spd-eval --help`` and ``spd-eval EXPERIMENT --help``: generated from the registries,
cheap to import, and Ctrl-C ending with one line and exit code 130."""

import os
import re
import shlex
import signal
import subprocess
import sys
import textwrap

import pytest
from helpers import ROOT, prints

from evaluation import cli, registry
from evaluation.settings import Settings

EXPERIMENTS = list(registry.experiments())


def _help(argv, capsys):
    with pytest.raises(SystemExit) as stop:
        cli.build_parser(cli._named(argv)).parse_args(argv)
    assert stop.value.code == 0
    return capsys.readouterr().out


def _flat(text):
    return " ".join(text.split())


def _own_actions(name):
    """The options ``name``'s ``add_arguments`` hook adds, from its own parser."""
    parser = cli.build_parser([name])
    groups = [g for g in parser._action_groups if g.title == f"{name} options"]
    return [a for g in groups for a in g._group_actions]


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_every_experiment_has_its_own_help(name, capsys):
    entry = registry.experiment(name)
    assert cli.main([name, "--help"]) == 0
    text = capsys.readouterr().out
    flat = _flat(text)
    assert text.startswith(f"usage: spd-eval {name} [options]")
    assert _flat(entry.help) in flat
    assert "examples:" in text and f"spd-eval {name} " in text
    for stem in entry.figure_stems:
        assert f"{stem}.png" in flat
    default = entry.methods_for(Settings.default())
    if default is not None:
        assert f"default methods: {' '.join(default)}" in flat
        quick = entry.methods_for(Settings.quick(), quick=True)
        assert (f"with --quick: {' '.join(quick)}" in flat) == (quick != default)
    # the experiment's own options, each with its default, and the shared ones after them
    top = _help(["--help"], capsys)
    for action in _own_actions(name):
        for flag in action.option_strings:
            assert flag in text
            if not any(a.option_strings == action.option_strings
                       for e in EXPERIMENTS if e != name and registry.experiment(e).in_all
                       for a in _own_actions(e)):
                assert flag not in top  # not in the top-level help
        assert "default" in action.help, f"{name} {action.option_strings}: no default stated"
    assert text.index(cli.COMMON_OPTIONS) > max(
        [text.index(f"{name} options")] if _own_actions(name) else [0])
    for flag in ("--out", "--seeds", "--n-jobs", "--quick", "--quiet", "--methods"):
        assert flag in text


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_every_example_of_the_help_is_a_valid_command_line(name):
    entry = registry.experiment(name)
    examples = entry.examples or (f"spd-eval {name} --quick --out {name}-quick",)
    for example in examples:
        argv = shlex.split(example)[1:]
        args = cli.build_parser(cli._named(argv)).parse_args(argv)
        assert args.experiments == [name]


def test_the_top_level_help_lists_every_experiment_and_no_experiment_option(capsys):
    text = _help(["--help"], capsys)
    for name, entry in registry.experiments().items():
        assert re.search(rf"^  {re.escape(name)} +\S", text, re.M), name
        assert _flat(entry.help) in _flat(text)
    assert "spd-eval EXPERIMENT --help" in text
    for flag in ("--learners", "--shapes", "--protocol", "--n-goals", "--torch-threads"):
        assert flag not in text


def test_options_of_an_experiment_not_run_are_refused(capsys, tmp_path):
    assert cli.main(["reproduce", "--learners", "pibb", "--out", str(tmp_path / "r")]) == 2
    assert "unrecognized arguments: --learners" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.integration
def test_the_methods_help_of_an_experiment_is_the_set_it_runs(tmp_path, standins, capsys):
    text = _flat(_help(["compare", "--help"], capsys))
    shown = re.search(r"default: compare: ([^.;]+)\.", text).group(1).split()
    out = tmp_path / "results"
    assert cli.main(["compare", "--quick", "--no-plots", "--quiet", "--out", str(out)]) == 0
    import pandas as pd

    assert list(dict.fromkeys(pd.read_csv(out / "compare.csv")["method"])) == shown


def test_the_top_level_help_imports_no_experiment_code():
    heavy = ["numpy", "pandas", "scipy", "sklearn", "matplotlib", "gymnasium", "methods",
             "spd_envs", "evaluation.harness", "evaluation.experiments.paper.runner"]
    out = prints(textwrap.dedent(f"""
        import contextlib, io, sys
        from evaluation import cli
        with contextlib.redirect_stdout(io.StringIO()):
            assert cli.main(["--help"]) == 0
        print([m for m in {heavy!r} if m in sys.modules])
    """))
    assert out == "[]"


@pytest.mark.parametrize("name", ["reproduce", "compare", "lasa", "rlasa", "generalize",
                                  "contact", "manipulability"])
def test_an_experiments_help_imports_neither_its_runner_nor_the_table_and_physics_libraries(
        name):
    # the help needs only the options and the default methods (cli.py beside the runner)
    runner = "evaluation.experiments.paper.runner" if name in ("reproduce", "compare") else (
        f"evaluation.experiments.{name}.runner")
    heavy = ["pandas", "scipy", "sklearn", "matplotlib", "mujoco", "evaluation.harness",
             "evaluation.datasets.lasa", runner]
    out = prints(textwrap.dedent(f"""
        import contextlib, io, sys
        from evaluation import cli
        with contextlib.redirect_stdout(io.StringIO()):
            assert cli.main([{name!r}, "--help"]) == 0
        print([m for m in {heavy!r} if m in sys.modules])
    """))
    assert out == "[]"


def test_a_registered_reference_is_imported_only_when_used(isolated_registries, tmp_path,
                                                           monkeypatch, capsys):
    (tmp_path / "lazy_study.py").write_text(textwrap.dedent("""
        from evaluation.registry import ExperimentResult

        def run(settings=None, **options):
            return ExperimentResult("lazy-study")

        def add_arguments(group):
            group.add_argument("--depth", type=int, default=3, help="how deep")
    """))
    monkeypatch.syspath_prepend(str(tmp_path))
    registry.register_experiment("lazy-study", "lazy_study:run", help="a study by reference",
                                 add_arguments="lazy_study:add_arguments")
    assert "lazy-study" in _help(["--help"], capsys)
    assert "lazy_study" not in sys.modules
    text = _help(["lazy-study", "--help"], capsys)
    assert "--depth" in text and "(default: 3)" in text  # the default appended to its help
    assert registry.run_experiment("lazy-study").name == "lazy-study"
    sys.modules.pop("lazy_study", None)


@pytest.mark.parametrize("hook", ["lazy_study", "lazy_study:", "lazy study:run", ":run"])
def test_a_malformed_reference_is_refused(isolated_registries, hook):
    with pytest.raises(ValueError, match="'package.module:name' reference"):
        registry.register_experiment("bad-ref", hook, help="x")


def test_examples_must_be_command_lines_of_the_experiment(isolated_registries):
    with pytest.raises(ValueError, match="starting 'spd-eval odd'"):
        registry.register_experiment("odd", lambda *a, **k: None, help="x",
                                     examples=["spd-eval other --quick"])


# ------------------------------------------------------------------------------- Ctrl-C

PLUGIN = '''
import sys, time
from evaluation.registry import ExperimentResult, register_experiment

def _wait(where):
    sys.stderr.write(f"waiting in {where}\\n")
    sys.stderr.flush()
    time.sleep(60)

if "{where}" == "import":
    _wait("import")

def run(settings=None, **options):
    _wait("run")
    return ExperimentResult("sleepy")

def _trial(ss, **kwargs):
    return 0

def run_pool(settings=None, *, n_jobs=1, progress=None, **options):
    from evaluation.parallel import Trial, run_trials

    run_trials([Trial("a", 0, _trial, {}), Trial("b", 0, _trial, {})], n_jobs=n_jobs)
    return ExperimentResult("sleepy-pool")

register_experiment("sleepy", run, help="waits to be interrupted")
register_experiment("sleepy-pool", run_pool, help="its two workers wait to be interrupted")
'''


def _sigint_as_at_a_terminal():
    # a test runner started in the background inherits SIGINT ignored, and so would the
    # child (Python then installs no KeyboardInterrupt handler): restore the default
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _interrupted(tmp_path, where, argv, waiting=1, group=False):
    """``python -m evaluation argv`` with a plug-in that waits in ``where``, sent SIGINT
    (to its process group: Ctrl-C at a terminal) once ``waiting`` processes wait; its
    exit code and stderr."""
    (tmp_path / "sleepy_plugin.py").write_text(PLUGIN.replace("{where}", where))
    info = tmp_path / "sleepy_plugin-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: sleepy-plugin\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text(
        f"[{registry.ENTRY_POINT_GROUP}]\nsleepy = sleepy_plugin\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), str(ROOT)])}
    proc = subprocess.Popen([sys.executable, "-m", "evaluation", *argv], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=group, preexec_fn=_sigint_as_at_a_terminal)
    for _ in range(waiting):
        line = proc.stderr.readline()
        assert line == f"waiting in {where}\n", line + proc.stderr.read()
    if group:
        os.killpg(proc.pid, signal.SIGINT)
    else:
        proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    return proc.returncode, err


@pytest.mark.integration
def test_ctrl_c_while_importing_prints_one_line_and_exits_130(tmp_path):
    code, err = _interrupted(tmp_path, "import", ["--help"])
    assert code == 130
    assert err == "spd-eval: interrupted\n"


@pytest.mark.integration
def test_ctrl_c_while_running_prints_one_line_and_exits_130(tmp_path):
    code, err = _interrupted(tmp_path, "run", ["sleepy", "--quiet", "--out", "results"])
    assert code == 130
    assert err == "spd-eval: interrupted; no output written\n"
    assert not (tmp_path / "results").exists()


def test_version_is_read_only_when_asked(capsys):
    from spd_envs._version import __version__

    assert cli.main(["--version"]) == 0
    assert capsys.readouterr().out == f"spd-eval {__version__}\n"


#: Makes each loky worker wait while it starts (``site`` imports it before anything else).
WORKER_START = '''
import sys, time
if "popen_loky_posix" in " ".join(sys.orig_argv):
    sys.stderr.write("waiting in worker\\n")
    sys.stderr.flush()
    time.sleep(30)
'''


@pytest.mark.integration
def test_ctrl_c_at_a_terminal_while_workers_start_prints_one_line(tmp_path):
    # before: each worker, interrupted by the process group's SIGINT while starting,
    # printed "Fatal Python error: init_import_site ... KeyboardInterrupt"; now the
    # workers inherit SIGINT ignored and spd-eval ends them
    (tmp_path / "sitecustomize.py").write_text(WORKER_START)
    code, err = _interrupted(tmp_path, "worker", ["sleepy-pool", "--n-jobs", "2", "--quiet",
                                                  "--out", "results"], waiting=2, group=True)
    assert code == 130
    assert err == "spd-eval: interrupted; no output written\n"
