"""The view after a protocol's last step (not a step of the file: what the page shows at the end).

The page (static/js/steps/done.js) shows the protocol's `end_text`, the completion code, and the way back
to the recruitment service: `completion.redirect_url` (http(s), or a path on this server) may hold `{code}`,
`{pid}`, `{PROLIFIC_PID}`, `{STUDY_ID}`, `{SESSION_ID}`, filled with the values the participant came with
(URL-encoded).
"""

from __future__ import annotations

import re
from typing import TYPE_CHECKING, Any, Literal
from urllib.parse import quote

from app.study.steps.base import ViewOut

if TYPE_CHECKING:
    from app.store import Participant

RECRUITMENT_PARAMS = ("PROLIFIC_PID", "STUDY_ID", "SESSION_ID")  # what Prolific appends to the study URL
PLACEHOLDERS = ("code", "pid", *RECRUITMENT_PARAMS)  # in completion.redirect_url


class DoneView(ViewOut):
    kind: Literal["done"]
    text: str
    completion_code: str | None
    redirect_url: str | None  # filled with the participant's own parameters


def view(
    participant: Participant, end_text: str, code: str | None, redirect_url: str | None
) -> dict[str, Any]:
    """The end page: the completion code and the redirect URL filled with the participant's parameters."""
    if redirect_url is not None:
        values = {k: (participant.recruitment or {}).get(k, "") for k in RECRUITMENT_PARAMS}
        values |= {"code": code or "", "pid": participant.external_pid or ""}
        redirect_url = re.sub(
            r"\{(\w+)\}", lambda m: quote(values.get(m.group(1), m.group(0)), safe=""), redirect_url
        )
    return {"kind": "done", "text": end_text, "completion_code": code, "redirect_url": redirect_url}
