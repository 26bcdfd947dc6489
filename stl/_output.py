"""Writing output safely and formatting numbers: the package's one copy of each.

Private to ``stl`` (and to the ``adversarial`` package, which may import it: adversarial sits above
stl). Two jobs:

* numbers as text: :func:`exact` (shortest text that reads back to the same float, for formulas
  and specs), :func:`short` (a few significant digits, for tables, messages and plot labels);
* files: :func:`check_output` refuses, before any work is done, an output path that would destroy
  an input or replace something that is not a regular file; :func:`atomic_write` writes through a
  temporary file in the same directory and renames it over the target, so that a reader never
  sees half a file and a failed write leaves the old file untouched. Written files get the mode
  a plain ``open()`` would give them (``0666`` less the umask), not ``mkstemp``'s ``0600``.

Example:
    >>> exact(0.1), exact(2.0), exact(float("inf")), short(1 / 3), short(-float("inf"))
    ('0.1', '2', 'inf', '0.333333', '-inf')
"""

from __future__ import annotations

import math
import os
import stat
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path

from stl.errors import STLError

__all__ = ["OutputError", "atomic_write", "atomic_write_text", "check_output", "exact", "json_number", "short"]


class OutputError(STLError):
    """An output path that must not be written (an input, a device, a directory...)."""


# ---------------------------------------------------------------------------------------------
# Numbers
# ---------------------------------------------------------------------------------------------


def exact(value: float) -> str:
    """Shortest text that parses back to exactly ``value``: ``2``, ``0.5``, ``1e+300``, ``inf``.

    Example:
        >>> exact(3.0), exact(-0.25), exact(1e16), exact(float("-inf")), exact(float("nan"))
        ('3', '-0.25', '1e+16', '-inf', 'nan')
    """
    value = float(value)
    if math.isnan(value):
        return "nan"
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    if value == int(value) and abs(value) < 1e16:
        return str(int(value))
    return repr(value)


def json_number(value: float | None) -> float | str | None:
    """``value`` for JSON output: a number, ``"inf"``/``"-inf"``, or ``None`` for NaN/missing.

    (JSON has no infinity; ``json.dumps`` would write the invalid token ``Infinity``.)

    Example:
        >>> json_number(0.5), json_number(float("-inf")), json_number(float("nan")), json_number(None)
        (0.5, '-inf', None, None)
    """
    if value is None or math.isnan(value):
        return None
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return value


def short(value: float, digits: int = 6, *, infinity: str = "inf") -> str:
    """``value`` to ``digits`` significant digits; ``infinity`` spells an infinite value.

    Example:
        >>> short(3.14159265, 4), short(2e-7), short(float("inf"), infinity="∞")
        ('3.142', '2e-07', '∞')
    """
    value = float(value)
    if math.isnan(value):
        return "nan"
    if math.isinf(value):
        return infinity if value > 0 else f"-{infinity}"
    return f"{value:.{digits}g}"


# ---------------------------------------------------------------------------------------------
# Files
# ---------------------------------------------------------------------------------------------


def _same_file(a: os.stat_result, b: os.stat_result) -> bool:
    return (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)


def check_output(
    path: str | os.PathLike[str], *, inputs: Iterable[str | os.PathLike[str]] = (), what: str = "output"
) -> Path:
    """Refuse an output path that must not be written; returns the path to write.

    The target may be a path that does not exist yet (its directory must), a regular file
    that is none of ``inputs``, or a character device or pipe (``/dev/stdout``, ``/dev/null``, a
    shell's ``>(...)``), which is written in place, never replaced. A symbolic link is followed:
    what it points to is what gets written, as ``open(path, "w")`` would do, and it must pass the
    same checks. A directory, a block device or a socket is refused.

    Args:
        path: the output file.
        inputs: files this run reads (they must survive it).
        what: how the message names the output (``"--output"``).

    Returns:
        the path to write (symbolic links resolved for regular files).

    Raises:
        OutputError: with a one-line message naming the path.

    Example:
        >>> import os, tempfile
        >>> d = tempfile.mkdtemp(); trace = os.path.join(d, "t.csv")
        >>> _ = open(trace, "w").write("time,x\\n0,1\\n")
        >>> check_output(trace, inputs=[trace], what="--output")
        Traceback (most recent call last):
          ...
        stl._output.OutputError: --output ...t.csv is an input of this run; write to another file
        >>> check_output(d)
        Traceback (most recent call last):
          ...
        stl._output.OutputError: output ... is a directory; give a file name
    """
    target = Path(path)
    shown = str(path)
    if not shown or shown.endswith(("/", os.sep)):
        raise OutputError(f"{what} {shown!r} is a directory name; give a file name")
    try:
        st: os.stat_result | None = os.stat(target)  # follows symbolic links
    except FileNotFoundError:
        st = None
    except OSError as err:
        raise OutputError(f"{what} {shown}: {err.strerror or err}") from None
    if st is None:
        if os.path.islink(target):
            raise OutputError(f"{what} {shown} is a symbolic link to nothing; remove it or give another name")
        parent = target.parent if str(target.parent) else Path(".")
        if not parent.is_dir():
            raise OutputError(f"{what} {shown}: No such file or directory ({parent} does not exist)")
    if st is not None:
        if stat.S_ISDIR(st.st_mode):
            raise OutputError(f"{what} {shown} is a directory; give a file name")
        if not (stat.S_ISREG(st.st_mode) or _is_stream(st)):
            raise OutputError(f"{what} {shown} is not a regular file; give a file name")
        for source in inputs:
            try:
                if _same_file(st, os.stat(source)):
                    raise OutputError(f"{what} {shown} is an input of this run; write to another file")
            except OSError:
                continue
    if st is not None and stat.S_ISREG(st.st_mode):
        return Path(os.path.realpath(target))
    return target


def _is_stream(st: os.stat_result) -> bool:
    """A character device or a pipe: written in place (a rename would replace the node)."""
    return stat.S_ISCHR(st.st_mode) or stat.S_ISFIFO(st.st_mode)


def atomic_write(
    path: str | os.PathLike[str],
    write: Callable[[str], None],
    *,
    inputs: Iterable[str | os.PathLike[str]] = (),
    what: str = "output",
) -> None:
    """Call ``write(tmp_path)`` on a new file next to ``path``, then rename it over ``path``.

    :func:`check_output` runs first (so an input or a directory is never replaced; a symbolic
    link's target is replaced, the link kept). The new file gets ``0666 & ~umask``; an existing
    file keeps its mode. On any failure the temporary file is removed and ``path`` is left as it
    was. A character device or a pipe (``/dev/stdout``) is written directly, never replaced.

    Args:
        path: the output file.
        write: writes the whole content to the path it is given.
        inputs: files that must not be overwritten.
        what: how messages name the output.

    Raises:
        OutputError: the path must not be written (see :func:`check_output`).
        OSError: the write itself failed (disk full, permission...).

    Example:
        >>> import os, tempfile
        >>> out = os.path.join(tempfile.mkdtemp(), "r.txt")
        >>> atomic_write(out, lambda tmp: open(tmp, "w").write("ok\\n"))
        >>> open(out).read()
        'ok\\n'
    """
    target = check_output(path, inputs=inputs, what=what)
    try:
        st: os.stat_result | None = os.stat(target)
    except FileNotFoundError:
        st = None
    if st is not None and _is_stream(st):
        write(str(target))
        return
    mode = 0o666 & ~_umask() if st is None else stat.S_IMODE(st.st_mode)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    os.close(fd)
    try:
        os.chmod(tmp, mode)
        write(tmp)
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def atomic_write_text(path: str | os.PathLike[str], text: str, *, what: str = "output") -> None:
    """:func:`atomic_write` of ``text`` (UTF-8) at ``path``, creating its parent directories.

    Example:
        >>> import os, tempfile
        >>> out = os.path.join(tempfile.mkdtemp(), "a", "r.txt")
        >>> atomic_write_text(out, "ok\\n"); open(out).read()
        'ok\\n'
    """
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda tmp: Path(tmp).write_text(text, encoding="utf-8"), what=what)


def _umask() -> int:
    # The only portable way to read the umask is to set it; put it back at once.
    mask = os.umask(0o022)
    os.umask(mask)
    return mask
