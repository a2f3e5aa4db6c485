"""What the commands share: checks of their outputs before any work, and the map an argument
names (the planner one names: :func:`midas.reproduce.policies.named_planner`)."""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from midas.cli.options import STDOUT
from midas.cli.outputs import CommandOutputs
from midas.errors import MidasError
from midas.io import check_writable_directory, write_atomic


def check_output(
    path: str | None, suffix: str | None = None, outputs: CommandOutputs | None = None
) -> None:
    """Fail before any work when an output file cannot be written: its directory is missing or
    read-only, the path is a directory or an existing file that cannot be replaced, or (with
    ``suffix``) its extension names another format than the one written; with ``outputs`` (the
    command's, ``args.outputs``), also when it is an existing file the command did not write
    (:meth:`CommandOutputs.claim`)."""
    if path is None or path == STDOUT:
        return
    target = Path(path)
    if not target.resolve().parent.is_dir():
        raise MidasError(f"{path}: directory {target.parent} does not exist")
    if target.is_dir():
        raise MidasError(f"{path}: is a directory; give a file name")
    if target.exists() and not target.is_file():
        raise MidasError(f"{path}: exists and is not a regular file")
    try:
        check_writable_directory(target.resolve().parent)
    except MidasError as exc:
        raise MidasError(f"{path}: {exc}") from None
    if suffix is not None and target.suffix.lower() != suffix:
        raise MidasError(f"{path}: this command writes {suffix} files; name the output *{suffix}")
    if outputs is not None:
        outputs.claim(path)


def emit_json(target: str | None, value: object) -> None:
    """Write ``value`` as JSON where ``--json`` says: nowhere (None), stdout (``-``) or a file,
    atomically."""
    if target is None:
        return
    text = json.dumps(value, indent=2) + "\n"
    if target == STDOUT:
        sys.stdout.write(text)
    else:
        write_atomic(target, text.encode())


@contextmanager
def progress_bar(total: int, unit: str, quiet: bool) -> Iterator[Callable[[int], object] | None]:
    """A progress bar with an ETA on stderr (tqdm) that counts ``total`` ``unit``; None (no
    bar) with ``--quiet`` or when stderr is not a terminal."""
    if quiet or not sys.stderr.isatty():
        yield None
        return
    from tqdm import tqdm

    bar = tqdm(total=total, unit=f" {unit}", file=sys.stderr, dynamic_ncols=True, leave=False)
    try:
        yield bar.update
    finally:
        bar.close()


#: The arguments that name what a command writes: a file, a directory or a path prefix.
OUTPUT_ARGUMENTS: tuple[str, ...] = ("json", "records", "replay", "out")


def _named_paths(value: object) -> list[Path]:
    """The existing paths an argument's value names: the value itself, or what follows a
    prefix such as ``checkpoint:``, for each string of a list."""
    values = value if isinstance(value, list | tuple) else [value]
    found = []
    for v in values:
        if not isinstance(v, str) or not v:
            continue
        for candidate in (v, v.split(":", 1)[-1]):
            if Path(candidate).exists():
                found.append(Path(candidate))
                break
    return found


def refuse_outputs_over_inputs(args: Any) -> None:
    """Fail before any work when an output argument names a file that another argument reads
    (``eval --dataset X.json --json X.json`` would replace the data set with its own result),
    a file of a suite directory an argument names (its manifest, its data sets) included."""
    inputs: dict[Path, str] = {}
    for name, value in vars(args).items():
        if name in OUTPUT_ARGUMENTS or name == "argv":
            continue
        for path in _named_paths(value):
            if path.is_file():
                inputs.setdefault(path.resolve(), name)
            elif (path / "manifest.json").is_file():  # a suite: its manifest and data sets
                for member in path.iterdir():
                    if member.is_file():
                        inputs.setdefault(member.resolve(), name)
    for name in OUTPUT_ARGUMENTS:
        value = getattr(args, name, None)
        if not isinstance(value, str) or value == STDOUT:
            continue
        out = Path(value).resolve()
        for path, source in inputs.items():
            if out == path or (out.exists() and out.samefile(path)):
                raise MidasError(
                    f"--{name} {value}: is also what --{source.replace('_', '-')} reads; "
                    "choose another output"
                )


def check_output_dir(path: str) -> None:
    """Fail before any work when ``path`` cannot be an output directory (an existing file, or a
    place where it cannot be made or written)."""
    target = Path(path)
    if target.exists() and not target.is_dir():
        raise MidasError(f"{path}: exists and is not a directory")
    existing = target
    while not existing.exists():
        existing = existing.parent
    try:
        check_writable_directory(existing.resolve())
    except MidasError as exc:
        raise MidasError(f"{path}: {exc}") from None


def network(map_name_or_path: str | None) -> Any:
    """The map a ``--map`` names (:func:`midas.roads.resolve.resolve_map`)."""
    from midas.roads.resolve import resolve_map

    return resolve_map(map_name_or_path)


def apply_threads(threads: int | None) -> None:
    """``--threads``: the simulator's parallel kernels and torch (where a planner loaded it) use
    that many threads; None leaves both at their defaults (one per core)."""
    if threads is None:
        return
    from midas.sim.world import set_simulator_threads

    set_simulator_threads(threads)
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(threads)
