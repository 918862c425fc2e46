"""Writing a figure to files, atomically and reproducibly."""

from __future__ import annotations

from pathlib import Path

from matplotlib import rc_context
from matplotlib.figure import Figure

from pinilc.errors import InvalidParameterError
from pinilc.files import atomic_open

__all__ = ["save_figure"]


def save_figure(fig: Figure, stem, formats=("png", "svg"), *, dpi: float = 150) -> list[Path]:
    """Write ``fig`` to ``stem.<format>`` for each format, atomically.

    Each file is written to a temporary name in the target directory and renamed into place,
    so an interrupted save never leaves a half-written figure under its final name. SVG and PDF
    carry no date and SVG ids use a fixed salt, so the same figure gives the same SVG bytes.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    stem : str or os.PathLike
        Path without extension (``out/fig3`` gives ``out/fig3.png`` and ``out/fig3.svg``); the
        directory is created if needed.
    formats : str or sequence of str
        Formats matplotlib can write (``"png"``, ``"svg"``, ``"pdf"``...).
    dpi : float
        Resolution of raster formats [dots per inch].

    Returns
    -------
    list of pathlib.Path
        The files written, in the order of ``formats``.
    """
    if not isinstance(fig, Figure):
        raise InvalidParameterError("fig", type(fig).__name__, "a matplotlib Figure")
    if isinstance(formats, str):
        formats = (formats,)
    formats = tuple(formats)
    supported = fig.canvas.get_supported_filetypes()
    for fmt in formats:
        if fmt not in supported:
            raise InvalidParameterError("formats", fmt, "formats matplotlib writes: "
                                        + ", ".join(sorted(supported)))
    if not formats:
        raise InvalidParameterError("formats", formats, "at least one format, e.g. ('png',)")
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    written = {}
    engine = fig.get_layout_engine()
    # vector formats first: their layout is computed as if each were saved alone (so the same
    # figure gives the same SVG bytes whatever else is saved); the formats after the first
    # reuse its layout (constrained layout was half of a figure's save time, measured in
    # `pinilc reproduce`)
    order = sorted(formats, key=lambda f: f not in ("svg", "pdf"))
    try:
        for i, fmt in enumerate(order):
            target = stem.parent / f"{stem.name}.{fmt}"
            with atomic_open(target, "wb") as fh, rc_context({"svg.hashsalt": "pinilc"}):
                metadata = {"Date": None} if fmt in ("svg", "pdf") else None
                fig.savefig(fh, format=fmt, dpi=dpi, metadata=metadata)
            written[fmt] = target
            if i == 0 and engine is not None:
                fig.set_layout_engine("none")
    finally:
        if engine is not None:
            fig.set_layout_engine(engine)
    written = [written[fmt] for fmt in formats]
    return written
