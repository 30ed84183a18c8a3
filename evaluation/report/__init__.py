"""Writing results: the summary tables (:mod:`~evaluation.report.tables`), the JSON
record of the run (:mod:`~evaluation.report.manifest`) and the atomic output
folder (:mod:`~evaluation.report.output`).
"""

from evaluation.report.manifest import (
    MANIFEST,
    WRITTEN_BY,
    machine_info,
    package_versions,
    write_manifest,
)
from evaluation.report.output import (
    OutputFolder,
    OutputFolderError,
    Terminated,
    check_output_folder,
)
from evaluation.report.tables import FORMATS, format_table, to_latex, to_markdown, write_tables

__all__ = [
    "FORMATS",
    "MANIFEST",
    "WRITTEN_BY",
    "OutputFolder",
    "OutputFolderError",
    "Terminated",
    "check_output_folder",
    "format_table",
    "machine_info",
    "package_versions",
    "to_latex",
    "to_markdown",
    "write_manifest",
    "write_tables",
]
