"""The README's "Your own system" snippet runs as printed and avoids its disc."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_your_own_system_snippet_runs_and_keeps_the_disc_clear():
    text = README.read_text(encoding="utf-8")
    section = text.split("## Your own system", 1)[1].split("\n## ", 1)[0]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    assert len(code.strip().splitlines()) <= 20
    scope: dict = {}
    exec(compile(code, "README.md", "exec"), scope)  # noqa: S102
    traj, barrier = scope["traj"], scope["barrier"]
    assert traj.barrier_values(barrier, [2.0, 0.1]).min() > 0
    assert traj.x[-1, 0] > 4.0  # it got past the disc, at speed
