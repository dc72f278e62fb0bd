"""Per-member random streams: member i's numbers come from its own seed, not from its batch."""

from __future__ import annotations

import torch


def member_generator(seed: int, stream: int) -> torch.Generator:
    """A generator for member ``seed``'s stream ``stream`` (1 = critic, 2 = actor, 11 = starts,
    12 = pushes).

    Mixing the stream in keeps each stream uncorrelated with the member's exploration noise,
    whose generator is seeded with the bare seed.
    """
    mixed = (int(seed) * 0x9E3779B97F4A7C15 + int(stream) * 0xBF58476D1CE4E5B9) % 2**63
    return torch.Generator().manual_seed(mixed)
