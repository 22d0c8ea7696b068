"""Hypothesis strategies: random bytes, and valid inputs with bytes flipped, cut or spliced."""

from __future__ import annotations

from hypothesis import strategies as st


def mutated(seed: bytes) -> st.SearchStrategy[bytes]:
    """``seed`` with up to 8 bytes replaced, truncated, or with random bytes inserted."""

    @st.composite
    def build(draw: st.DrawFn) -> bytes:
        data = bytearray(seed)
        for _ in range(draw(st.integers(0, 8))):
            i = draw(st.integers(0, max(0, len(data) - 1)))
            op = draw(st.sampled_from(["flip", "cut", "insert"]))
            if op == "flip" and data:
                data[i] = draw(st.integers(0, 255))
            elif op == "cut":
                del data[i:]
            else:
                data[i:i] = draw(st.binary(max_size=16))
        return bytes(data)

    return build()


def wire(seed: bytes) -> st.SearchStrategy[bytes]:
    """Random bytes, or a mutated valid stream."""
    return st.one_of(st.binary(max_size=512), mutated(seed))
