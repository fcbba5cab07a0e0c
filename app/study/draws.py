"""Hidden draws: every piece of a participant's hidden truth comes from a key of its own.

At entry each participant gets a 128-bit secret (`new_secret`: `secrets.token_bytes(16)`, kept in their
progress, never sent to the page). Every draw (a passive trial's stimuli, the sides of a passive block, the
training items, the hunts' order, a hunt's world: classes, features, recognition noise, start pose) has a
key of its own, `draw_key(secret, label)` = BLAKE2b-128 keyed with the secret over the draw's label:

| label | draw |
|---|---|
| `passive/{step}/{trial}/{attempt}/{redraw}` | a passive trial's pair of stimuli |
| `passive-sides/{step}/{block}` | the treasure's sides in a passive block (balanced) |
| `2/{step}` | an active-training step's items |
| `3/{step}` | the order of a shuffled active step's hunts |
| `hunt/{step}/{trial}/{attempt}` | a hunt's world; its episode seed is the key as an integer |

A draw's numpy generator is seeded with `SeedSequence(int(key, 16))` (`rng`). A passive trial stores its
key (`draw`); a hunt's episode seed is its key as a 128-bit integer (`seed`), so its log header and the
store reproduce the world. A key tells nothing of the secret or of any other key, so a participant who
could invert a whole generator from what they see would still learn nothing about the next trial.
"""

from __future__ import annotations

import hashlib
import secrets

import numpy as np

SECRET_BYTES = 16  # each participant's secret: 128 bits


def new_secret() -> str:
    """A participant's secret: 128 bits from the operating system's CSPRNG, as 32 hex digits."""
    return secrets.token_bytes(SECRET_BYTES).hex()


def draw_key(secret_hex: str, label: str) -> str:
    """The 128-bit key (32 hex digits) of one hidden draw: BLAKE2b keyed with the participant's secret
    over the draw's label."""
    return hashlib.blake2b(label.encode("utf-8"), key=bytes.fromhex(secret_hex), digest_size=16).hexdigest()


def rng(key_hex: str) -> np.random.Generator:
    """The generator of the draw whose key is `key_hex`."""
    return np.random.default_rng(np.random.SeedSequence(int(key_hex, 16)))


def seed(secret_hex: str, *parts: int | str) -> int:
    """A 128-bit seed for the draw labelled by `parts` joined with `/` (its key as an integer)."""
    return int(draw_key(secret_hex, "/".join(str(x) for x in parts)), 16)
