import json
import os
import signal

import numpy as np
import pandas as pd
import pytest

from evaluation import report
from evaluation.parallel import MissingExtraError


@pytest.fixture
def table():
    return pd.DataFrame({"method": ["gmr_4", "spd-dmp"], "error": [0.0123, 3.2e-6],
                         "n": [4, 0]})


def test_write_tables_formats(tmp_path, table):
    written, problems = report.write_tables({"t": table}, tmp_path, ["csv", "markdown", "latex"])
    assert problems == []
    assert sorted(p.name for p in written) == ["t.csv", "t.md", "t.tex"]
    back = pd.read_csv(tmp_path / "t.csv")
    pd.testing.assert_frame_equal(back, table)
    md = (tmp_path / "t.md").read_text()
    assert "| method" in md and "0.0123" in md
    tex = (tmp_path / "t.tex").read_text()
    assert r"\begin{tabular}{lrr}" in tex and r"gmr\_4" in tex
    assert r"3.2 \times 10^{-6}" in tex
    blanks = report.to_latex(pd.DataFrame({"n": pd.array([1, None], dtype="Int64"),
                                           "x": [np.nan, 1.0]}))
    assert "-- & 1" in blanks and "1 & --" in blanks and "NA" not in blanks


def test_markdown_without_tabulate_still_writes_csv(tmp_path, table, monkeypatch):
    def missing(*args, **kwargs):
        raise MissingExtraError("Markdown tables need tabulate; install spd-dmp[report]")

    monkeypatch.setattr(report.tables, "to_markdown", missing)
    written, problems = report.write_tables({"a": table, "b": table}, tmp_path)
    assert [p.name for p in written] == ["a.csv", "b.csv"]
    assert len(problems) == 1 and "spd-dmp[report]" in problems[0]
    assert "method" in report.format_table(table)


def test_manifest_records_run(tmp_path):
    record = report.write_manifest(tmp_path / "run.json", seeds=[0, np.int64(1)],
                                   settings={"a": (1, 2)})
    loaded = json.loads((tmp_path / "run.json").read_text())
    assert loaded == record
    assert loaded["seeds"] == [0, 1]
    assert loaded["versions"]["numpy"] == np.__version__
    machine = loaded["machine"]
    assert machine["cpu_model"] and machine["logical_cpus"] >= 1
    assert isinstance(machine["blas"], list)


def test_output_folder_appears_only_on_success(tmp_path):
    out = tmp_path / "results"
    with pytest.raises(RuntimeError):
        with report.OutputFolder(out) as folder:
            (folder / "half.csv").write_text("x\n")
            raise RuntimeError("boom")
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []
    with report.OutputFolder(out) as folder:
        (folder / "old.csv").write_text("x\n")
        report.write_manifest(folder / report.MANIFEST)
    assert (out / report.MANIFEST).is_file()
    # a second run replaces the first
    with report.OutputFolder(out) as folder:
        (folder / "new.csv").write_text("x\n")
        report.write_manifest(folder / report.MANIFEST)
    assert sorted(p.name for p in out.iterdir()) == ["new.csv", report.MANIFEST]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results"]


def test_output_folder_refuses_foreign_content(tmp_path):
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "thesis.tex").write_text("x")
    with pytest.raises(ValueError, match="not an spd-eval output folder"):
        report.OutputFolder(tmp_path / "mine")
    (tmp_path / "file").write_text("x")
    with pytest.raises(ValueError, match="existing file"):
        report.OutputFolder(tmp_path / "file")
    with pytest.raises(ValueError, match="cannot be written"):
        report.OutputFolder(tmp_path / "file" / "sub")


# --------------------------------------------------------------------------- only our files


def _earlier_output(out, *names):
    with report.OutputFolder(out) as folder:
        for name in names:
            (folder / name).parent.mkdir(parents=True, exist_ok=True)
            (folder / name).write_text("x\n")
        report.write_manifest(folder / report.MANIFEST)


def test_manifest_lists_every_file_written(tmp_path):
    out = tmp_path / "results"
    _earlier_output(out, "a.csv", "figs/b.png")
    record = json.loads((out / report.MANIFEST).read_text())
    assert record["written_by"] == "spd-eval"
    assert record["output_files"] == ["a.csv", "figs/b.png", report.MANIFEST]


@pytest.mark.parametrize("manifest", ["{}", "[1]", "not json", json.dumps(
    {"written_by": "spd-eval", "output_files": ["important.py"]}).replace("spd-eval", "other")])
def test_a_folder_whose_manifest_is_not_ours_is_refused(tmp_path, manifest):
    proj = tmp_path / "proj"
    proj.mkdir()
    (proj / report.MANIFEST).write_text(manifest)
    (proj / "important.py").write_text("x")
    with pytest.raises(report.OutputFolderError, match="nothing was removed"):
        report.OutputFolder(proj)
    assert sorted(p.name for p in proj.iterdir()) == ["important.py", report.MANIFEST]


def test_files_a_user_added_to_an_earlier_output_are_never_removed(tmp_path):
    out = tmp_path / "results"
    _earlier_output(out, "a.csv", "figs/b.png")
    (out / "figs" / "notes.txt").write_text("mine")
    with pytest.raises(report.OutputFolderError, match=r"1 file\(s\) .*figs/notes.txt"):
        report.OutputFolder(out)
    (out / "figs" / "notes.txt").unlink()
    (out / "empty").mkdir()
    with pytest.raises(report.OutputFolderError, match="empty/"):
        report.OutputFolder(out)
    assert (out / "empty").is_dir() and (out / "a.csv").is_file()


def test_a_manifest_pointing_outside_the_folder_is_refused(tmp_path):
    out = tmp_path / "results"
    _earlier_output(out, "a.csv")
    record = json.loads((out / report.MANIFEST).read_text())
    for bad in ("../victim.txt", str(tmp_path / "victim.txt")):
        record["output_files"] = [bad, "a.csv", report.MANIFEST]
        (out / report.MANIFEST).write_text(json.dumps(record))
        with pytest.raises(report.OutputFolderError, match="outside the folder"):
            report.OutputFolder(out)


def test_an_earlier_output_is_replaced_file_by_file(tmp_path):
    out = tmp_path / "results"
    _earlier_output(out, "a.csv", "figs/b.png", "gone.csv")
    (out / "gone.csv").unlink()  # listed files the user deleted are fine
    _earlier_output(out, "c.csv")
    assert sorted(p.name for p in out.iterdir()) == ["c.csv", report.MANIFEST]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results"]


def test_a_file_added_during_the_run_is_kept_and_so_is_the_new_output(tmp_path):
    out = tmp_path / "results"
    _earlier_output(out, "a.csv")
    with pytest.raises(report.OutputFolderError, match="added during the run"):
        with report.OutputFolder(out) as folder:
            (folder / "new.csv").write_text("x\n")
            report.write_manifest(folder / report.MANIFEST)
            (out / "mine.txt").write_text("mine")
    assert (out / "mine.txt").read_text() == "mine" and (out / "a.csv").is_file()
    kept = [p for p in tmp_path.iterdir() if p.name.startswith("results.unpublished-")]
    assert len(kept) == 1 and (kept[0] / "new.csv").is_file()


# --------------------------------------------------------------------------- one run at a time


def test_a_second_writer_of_the_same_folder_fails_fast(tmp_path):
    out = tmp_path / "results"
    first = report.OutputFolder(out)
    holder = rf"another spd-eval run \(process {os.getpid()}\)"
    with pytest.raises(report.OutputFolderError, match=holder):
        report.OutputFolder(out)
    with first as folder:
        report.write_manifest(folder / report.MANIFEST)
        with pytest.raises(report.OutputFolderError, match="another spd-eval run"):
            report.OutputFolder(out)
    second = report.OutputFolder(out)  # released
    second.close()
    report.OutputFolder(tmp_path / "other").close()  # other folders are not locked
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results"]


# --------------------------------------------------------------------------- SIGTERM


def test_the_sigterm_handler_is_restored_after_the_run(tmp_path):
    before = signal.getsignal(signal.SIGTERM)
    with report.OutputFolder(tmp_path / "results") as folder:
        assert signal.getsignal(signal.SIGTERM) is not before
        report.write_manifest(folder / report.MANIFEST)
    assert signal.getsignal(signal.SIGTERM) is before
    with pytest.raises(report.Terminated):
        with report.OutputFolder(tmp_path / "again"):
            os.kill(os.getpid(), signal.SIGTERM)
    assert signal.getsignal(signal.SIGTERM) is before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results"]


def test_a_dropped_output_folder_releases_its_lock(tmp_path):
    out = tmp_path / "results"
    report.OutputFolder(out)  # never entered, never closed
    report.OutputFolder(out).close()
    assert list(tmp_path.iterdir()) == []
