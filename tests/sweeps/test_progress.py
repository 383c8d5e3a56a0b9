"""Sweep progress: a tqdm bar on a terminal, one final line elsewhere."""

from __future__ import annotations

import io

from resilient_dsc.sweeps.progress import Progress


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_not_a_terminal_prints_only_the_final_line():
    out = io.StringIO()
    p = Progress(30, 10, stream=out)
    p.start()
    p.update(10)
    p.update(10, failed=3)
    assert out.getvalue() == ""  # quiet while running
    p.close()
    (line,) = out.getvalue().splitlines()
    assert line.startswith("sweep: 30/30 simulations (10 already done) failed 3 | ")
    assert "sims/s | took 0:00:0" in line


def test_terminal_shows_a_bar_with_done_total_rate_and_eta():
    out = Terminal()
    p = Progress(40, 10, stream=out)
    p.start()
    p.update(10, failed=1)
    p.bar.refresh()  # tqdm redraws at most every mininterval
    text = out.getvalue()
    assert "\rsweep (10 already done, failed 1)" in text
    assert "20/40 simulations" in text and "sim/s" in text and "<" in text  # rate and ETA
    p.close()
    assert out.getvalue().splitlines()[-1].startswith("sweep: 20/40 simulations")
    assert "ETA " in out.getvalue().splitlines()[-1]


def test_disabled_prints_nothing():
    out = Terminal()
    p = Progress(5, stream=out, enabled=False)
    p.start()
    p.update(5)
    p.close()
    assert out.getvalue() == ""
