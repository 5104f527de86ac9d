"""What a trial is, once: its outcome classes and the run modes (paper §5.1, §5.2)."""

from __future__ import annotations

from typing import Literal, get_args

#: The paper's outcome classes: success, robot error (E_r), planner error (E_p), not counted.
Outcome = Literal["s", "e_r", "e_p", "ignored"]
#: The rows of Figure 15: trials drawn from the initial density, from the empirical density,
#: and the best reachable grasp of the empirical density.
Mode = Literal["initial", "empirical", "best_achievable"]

OUTCOMES: tuple[Outcome, ...] = get_args(Outcome)
MODES: tuple[Mode, ...] = get_args(Mode)
#: The classes counted in the rates (r_rp = s / (s + e_r + e_p), eq. 17).
COUNTED: tuple[Outcome, ...] = ("s", "e_r", "e_p")
