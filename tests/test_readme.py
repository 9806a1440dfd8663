"""The README's library example, executed as written (so it cannot drift)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

REPO_ROOT = Path(__file__).resolve().parents[1]


def _readme_example() -> str:
    text = (REPO_ROOT / "README.md").read_text(encoding="utf-8")
    m = re.search(
        r"<!-- readme-example:start -->\s*```python\n(.*?)```\s*<!-- readme-example:end -->",
        text,
        flags=re.S,
    )
    assert m, "README.md lost its marked example block"
    return m.group(1)


def test_readme_ompl_example_plans_a_safe_path(capsys):
    ns: dict = {}
    exec(compile(_readme_example(), "README.md", "exec"), ns)  # noqa: S102
    ss, vc = ns["ss"], ns["vc"]
    assert ss.haveExactSolutionPath(), "the README example found no exact path"
    path = ns["path"]
    assert path.ndim == 2
    assert path.shape[1] == 6
    assert len(path) >= 2
    assert vc.is_valid_batch(path).all(), "README example path violates the checker"
    assert np.all(np.abs(path) <= np.pi + 1e-12)
    assert "waypoints" in capsys.readouterr().out
