"""The report's output files: this program's mark in them, and atomic writes.

A figure or animation written by hybrid_qp carries a mark that says so, and only a file
with that mark is ever replaced (and only with ``--force``,
:func:`hybrid_qp.output.check_new_file`): a PNG its ``Software`` text chunk, a GIF its
comment, an HTML animation a comment as its last line. Files are written through
:func:`hybrid_qp.atomic.write_atomic` (a temporary name in the target's directory, renamed
onto it), so an interrupted write leaves the old file (or none), never half of one.
"""

from __future__ import annotations

from pathlib import Path

from PIL import Image

from hybrid_qp.output import check_new_file

__all__ = ["MARK", "HTML_MARK", "is_own_output", "check_output_file"]

MARK = "hybrid_qp"
HTML_MARK = "<!-- written by hybrid_qp -->"


def is_own_output(path: Path) -> bool:
    """The file carries hybrid_qp's mark (PNG ``Software`` chunk, GIF comment, HTML line)."""
    suffix = path.suffix.lower()
    if suffix in (".html", ".htm"):  # the mark is the file's last line
        with path.open("rb") as fh:
            fh.seek(max(path.stat().st_size - 256, 0))
            return HTML_MARK.encode() in fh.read()
    with Image.open(path) as img:
        if img.format == "PNG":
            return str(img.info.get("Software", "")).startswith(MARK)
        if img.format == "GIF":
            c = img.info.get("comment", b"")
            return (c.decode("latin-1") if isinstance(c, bytes) else str(c)).startswith(MARK)
    return False


def check_output_file(path: str | Path, action: str, force: bool) -> Path:
    """``path`` checked as a figure/animation target (:func:`check_new_file` with the mark)."""
    return check_new_file(path, action, force=force, ours=is_own_output)
