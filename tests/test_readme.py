"""The README's Python example runs as printed (STYLE: "The README's example runs in CI")."""

from __future__ import annotations

import re
from pathlib import Path

README = Path(__file__).resolve().parent.parent / "README.md"


def test_readme_python_example_runs(capsys):
    text = README.read_text(encoding="utf-8")
    section = text[text.index("## Your robot in a few lines"):]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    namespace: dict = {}
    exec(compile(code, str(README), "exec"), namespace)  # noqa: S102 — our own README
    result = namespace["result"]
    assert result.status in ("converged", "not a minimum in k"), result.reason
    assert result.mu > 0 and result.gains.shape == (3,)
    out = capsys.readouterr().out
    assert str(result.status) in out and result.status_line in out
    # Each gain the solver holds at a bound is named in the status line (K_P1, K_D1, K_I1).
    names = ["K_P1", "K_D1", "K_I1"]
    assert [b["gain"] for b in result.at_bounds] == \
        [names[j] for j in sorted(result.saddle.checks["active_bounds"])]
    assert all(f"{b['gain']} at its {b['bound']} bound" in result.status_line
               for b in result.at_bounds)
    # The robustness–performance curve: J* falls as μ rises, from just above μ*.
    points = result.curve.points
    assert len(points) >= 6 and points[0].mu == result.smallest.mu * 1.01
    assert all(a.J > b.J for a, b in zip(points, points[1:]))
    judged = namespace["judged"]
    assert judged.monte_carlo.samples == 4 and set(judged.metrics["bias p1"]) == {"initial", "tuned"}
    # Judged with the game's weights (R = 1e-4·I), as the example says, and its comment holds:
    # the tuned gains' incremental gain on the bias is within the certified μ*.
    game = namespace["game"]
    assert game.weights == result.game.problem.weights and game.weights.R[0, 0] == 1e-4
    assert judged.metrics["bias p1"]["tuned"]["incremental_gain"] <= result.mu
