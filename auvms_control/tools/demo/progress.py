"""The demo's progress line on stderr."""
from __future__ import annotations

import sys
import time

class Progress:
    """One line on stderr: a bar when it is a terminal, a line every 10 % otherwise."""

    def __init__(self, duration: float, stream=sys.stderr):
        self.duration = duration
        self.stream = stream
        self.tty = hasattr(stream, 'isatty') and stream.isatty()
        self.next_pct = 10
        self.last = 0.0

    def show(self, sim_time: float, rtf: float | None, force: bool = False):
        frac = min(1.0, sim_time / self.duration) if self.duration > 0 else 0.0
        rtf_text = '-' if rtf is None else f'{rtf:.1f}x'
        if self.tty:
            now = time.monotonic()
            if not force and now - self.last < 0.2:
                return
            self.last = now
            bar = '#' * int(30 * frac) + '-' * (30 - int(30 * frac))
            self.stream.write(f'\rauvms demo [{bar}] {sim_time:6.2f}/{self.duration:g} s sim  '
                              f'{rtf_text} real time ')
            self.stream.flush()
        elif 100 * frac >= self.next_pct or (force and self.next_pct <= 100):
            self.stream.write(f'auvms demo: {sim_time:.2f}/{self.duration:g} s sim ({100 * frac:.0f} %), '
                              f'{rtf_text} real time\n')
            self.stream.flush()
            while 100 * frac >= self.next_pct:
                self.next_pct += 10

    def end(self):
        if self.tty:
            self.stream.write('\n')
            self.stream.flush()
