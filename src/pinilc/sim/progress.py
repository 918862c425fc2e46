"""tqdm progress over iterations and simulated time (off when not wanted)."""

from __future__ import annotations

from pinilc.sim.engines.build import print_note


class ProgressBar:
    """Context manager giving ``update(iteration, fraction)`` for :func:`run_experiment`.

    The bar counts simulated seconds over all iterations, with the time left; disabled it
    costs nothing. :attr:`on_build` is the ``on_build`` of :func:`run_experiment`.
    """

    def __init__(self, scenario, enabled: bool = True, desc: str | None = None):
        self.enabled = enabled
        self.duration = float(scenario.duration)
        self.iterations = int(scenario.iterations)
        self.total = self.duration * self.iterations
        self.desc = desc or scenario.name
        self._bar = None
        self._last = 0.0

    def __enter__(self):
        if self.enabled:
            from tqdm.auto import tqdm

            self._bar = tqdm(total=self.total, desc=self.desc, unit="sim s", leave=False,
                             bar_format="{l_bar}{bar}| {n:.2f}/{total:.1f} sim s "
                                        "[{elapsed}<{remaining}{postfix}]")
        return self

    @property
    def on_build(self):
        """:func:`~pinilc.sim.engines.build.print_note` when enabled, else None."""
        return print_note if self.enabled else None

    def update(self, iteration: int, fraction: float) -> None:
        if self._bar is None:
            return
        pos = (iteration - 1 + fraction) * self.duration
        self._bar.set_postfix_str(f"iteration {iteration}/{self.iterations}")
        self._bar.update(max(0.0, pos - self._last))
        self._last = max(self._last, pos)

    def __exit__(self, *exc):
        if self._bar is not None:
            self._bar.close()
        return False


__all__ = ["ProgressBar"]
