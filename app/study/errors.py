"""What the study runner refuses, by kind; the web app answers each with its own status (app.web.errors).

| exception | when | HTTP |
|---|---|---|
| `StudyClosed` | no such study, or it is closed to new participants | 403 |
| `Refused` | this entry cannot go on: a recruitment id that took part, an excluded or deleted one | 409 |
| `OpenElsewhere` | another page (tab, browser) runs the participant's study: this one may take over | 409 |
| `NotCurrent` | the page sent something for a step or trial that is not the participant's current one | 409 |
| `TooEarly` | the page moved on before the server's minimum time for the item (`wait_ms`: how long) | 425 |
| `InvalidInput` | what the page sent cannot be taken (no consent, an option out of range, ...) | 422 |

`NotCurrent`, `TooEarly` and `InvalidInput` are `ValueError`s: bad input, named in the message.
"""

from __future__ import annotations


class StudyClosed(Exception):
    """The study is not open (or does not exist) for new participants."""


class Refused(Exception):
    """This entry cannot go on (a recruitment id that has taken part, an excluded participant)."""


class OpenElsewhere(Exception):
    """Another page (a tab, a browser) holds the participant's study (app.study.runner, Pages)."""


class NotCurrent(ValueError):
    """The page sent something for a step or trial that is not the participant's current one."""


class TooEarly(ValueError):
    """The page moved on before the server's minimum time for the current item had passed."""

    def __init__(self, message: str, wait_ms: int) -> None:
        super().__init__(message)
        self.wait_ms = wait_ms


class InvalidInput(ValueError):
    """What the page sent cannot be taken; the message names the field and the value."""
