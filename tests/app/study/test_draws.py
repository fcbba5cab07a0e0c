"""Hidden draws: a key per draw, from all 128 bits of the participant's secret."""

from __future__ import annotations

import hashlib

import numpy as np

from app.study.draws import draw_key, new_secret, rng, seed

SECRET = "00112233445566778899aabbccddeeff"


def test_a_key_is_blake2b_128_keyed_with_the_secret_over_the_label():
    expected = hashlib.blake2b(b"hunt/8/0/0", key=bytes.fromhex(SECRET), digest_size=16).hexdigest()
    assert draw_key(SECRET, "hunt/8/0/0") == expected and len(expected) == 32
    assert seed(SECRET, "hunt", 8, 0, 0) == int(expected, 16) < 2**128


def test_every_bit_of_the_secret_and_every_label_gives_another_key():
    keys = {draw_key(SECRET, "passive/3/0/0/0")}
    for bit in range(128):
        flipped = int(SECRET, 16) ^ (1 << bit)
        keys.add(draw_key(f"{flipped:032x}", "passive/3/0/0/0"))
    keys |= {draw_key(SECRET, f"passive/3/0/{attempt}/0") for attempt in range(1, 5)}
    assert len(keys) == 1 + 128 + 4


def test_a_draws_generator_is_its_keys_and_a_secret_is_128_fresh_bits():
    key = draw_key(SECRET, "passive-sides/3/0")
    again = np.random.default_rng(np.random.SeedSequence(int(key, 16)))
    assert np.array_equal(rng(key).integers(0, 1 << 30, 8), again.integers(0, 1 << 30, 8))
    secrets = {new_secret() for _ in range(50)}
    assert len(secrets) == 50 and all(len(s) == 32 and int(s, 16) >= 0 for s in secrets)
