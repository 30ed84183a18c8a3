"""Paths of the repository the tests read (docs pages, README, data)."""

from pathlib import Path

#: The repository's root folder.
ROOT = Path(__file__).resolve().parents[1]
