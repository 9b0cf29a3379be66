"""``quadtrack-dataset``: regenerate the files, draw the gallery."""

from __future__ import annotations
import argparse
import json
import os
import sys
from pathlib import Path
from typing import Sequence
from quad_envs.dataset.records import INDEX_FILE, SOURCE_FOLDER
from quad_envs.dataset.generate import generate, write_dataset
from quad_envs.dataset.plots import plot_complexity, plot_gallery
from quad_envs._cli import OneLineParser


def _default_out() -> Path | None:
    return SOURCE_FOLDER if (SOURCE_FOLDER.parent / "pyproject.toml").is_file() else None


def main(argv: Sequence[str] | None = None) -> int:
    """``quadtrack-dataset regenerate [--out DIR]`` | ``quadtrack-dataset plots --out DIR [--names ...]``."""
    parser = OneLineParser(prog="quadtrack-dataset", description="The QuadTrack trajectory dataset.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=OneLineParser)
    regen = sub.add_parser("regenerate", help="rewrite the CSVs and index.json from generate()")
    regen.add_argument("--out", type=Path, default=None,
                       help="folder to write (default: the source checkout's trajectories/ folder)")
    plots = sub.add_parser("plots", help="write gallery.png and complexity_common.png")
    plots.add_argument("--out", type=Path, required=True, help="folder for the PNGs")
    plots.add_argument("--dpi", type=int, default=80, help="resolution of the PNGs (default 80)")
    plots.add_argument("--names", nargs="+", metavar="NAME", default=None,
                       help="draw only these trajectories in the gallery (default: all)")
    plots.add_argument("--procedural", type=int, default=0, metavar="N",
                       help="also draw N procedural paths (seeds 0..N-1) into procedural_gallery.png")
    args = parser.parse_args(argv)
    try:
        return _run(parser, args)
    except (ValueError, OSError) as exc:  # a refused folder, an unwritable path: one line, exit 2
        print(f"{parser.prog}: error: {' '.join(str(exc).split()) or type(exc).__name__}", file=sys.stderr)
        return 2


def _run(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    if args.command == "regenerate":
        out = args.out if args.out is not None else _default_out()
        if out is None:
            parser.error("no source checkout found: pass --out DIR")
        folder = write_dataset(out)
        print(f"wrote {len(names_in(folder))} trajectories and {INDEX_FILE} to {folder}")
        return 0
    if args.out.exists() and not args.out.is_dir():
        parser.error(f"--out {args.out} is a file; the PNGs go into a folder")
    if args.dpi <= 0:
        parser.error("--dpi must be positive")
    if args.procedural < 0:
        parser.error("--procedural must be >= 0")
    dataset = generate()
    shown = dataset
    if args.names is not None:
        unknown = [n for n in args.names if n not in dataset]
        if unknown:
            parser.error(f"unknown trajectory name(s): {', '.join(unknown)}")
        shown = {n: dataset[n] for n in args.names}
    args.out.mkdir(parents=True, exist_ok=True)
    gallery = plot_gallery(shown, args.out / "gallery.png", dpi=args.dpi)
    chart = plot_complexity(dataset, args.out / "complexity_common.png", dpi=max(args.dpi, 60))
    print(f"wrote {gallery} and {chart}")
    if args.procedural:
        print(f"wrote {plot_procedural(args.procedural, args.out / 'procedural_gallery.png', args.dpi)}")
    return 0


def plot_procedural(n: int, path, dpi: int = 80) -> Path:
    """A gallery of ``n`` procedural draws, draw k from ``np.random.default_rng(k)``."""
    import numpy as np

    from quad_envs.dataset.procedural import draw
    from quad_envs.dataset.records import Trajectory

    samples = {}
    for k in range(n):
        points, family = draw(np.random.default_rng(k))
        samples[f"{family}_{k}"] = Trajectory(f"{family} (seed {k})", points, ("train",))
    return plot_gallery(samples, path, dpi=dpi)


def names_in(folder: str | os.PathLike) -> list[str]:
    """The names listed by ``index.json`` in ``folder``."""
    return [e["name"] for e in json.loads((Path(folder) / INDEX_FILE).read_text(encoding="utf-8"))]


if __name__ == "__main__":
    sys.exit(main())
