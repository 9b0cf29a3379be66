"""Command-line helpers shared by the console scripts."""

from __future__ import annotations

import argparse


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line (``PROG: error: ... (see --help)``, exit 2),
    without the usage block."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {' '.join(str(message).split())} (see --help)\n")


def comma_items(text: str) -> list[str]:
    """The stripped items of a comma-separated list; ValueError for an empty one (``a,,b``, ``a,``)."""
    items = [item.strip() for item in str(text).split(",")]
    if not all(items):
        raise ValueError(f"{text!r} has an empty entry")
    return items
