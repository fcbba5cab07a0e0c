"""`treasurehunt fit passive` and `fit recover passive` (`command`'s docstring says what they write).

| module | its job |
|---|---|
| `command` | the options; `fit passive`'s run and console summary |
| `document` | the JSON document of a fit |
| `tables` | the CSV tables of `--figures` |
| `figures` | the figures of a fit and of a recovery |
| `recovery` | `fit recover passive`: simulated participants, fitted, against their truth |
"""

from app.commands.fit.passive.command import add_fit_arguments, add_recover_arguments, run_fit
from app.commands.fit.passive.recovery import run_recover

__all__ = ["add_fit_arguments", "add_recover_arguments", "run_fit", "run_recover"]
