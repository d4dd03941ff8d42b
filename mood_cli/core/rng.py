"""One run's own state of torch's global random number generator, so several seeded runs can take turns
in one process and each draws exactly the numbers it would draw alone.

A run seeded ``k`` draws from the global generator (``torch.manual_seed(k)``) for its weights'
initialisation, its policy's samples and PPO's minibatch order. :class:`RngStream` captures the
generator's state where the run's own set-up left it; every piece of that run's work then runs inside
``with stream.active():``, which puts the run's state in, and on leaving keeps the state the work left
and puts back the one it found::

    torch.manual_seed(k); build(k); stream_k = RngStream()     # for each seed
    with stream_k.active():                                    # then, taking turns
        policy_k.sample(obs_k)
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import torch

__all__ = ["RngStream"]


class RngStream:
    """The global CPU generator's state (and the CUDA device's, for a run on a GPU), captured now."""

    def __init__(self, device: torch.device | str = "cpu") -> None:
        self.device = torch.device(device)
        self.cuda = self.device.type == "cuda"
        self.cpu_state, self.cuda_state = self._get()

    def _get(self) -> tuple[torch.Tensor, torch.Tensor | None]:
        return torch.get_rng_state(), torch.cuda.get_rng_state(self.device) if self.cuda else None

    def _set(self, cpu: torch.Tensor, cuda: torch.Tensor | None) -> None:
        torch.set_rng_state(cpu)
        if cuda is not None:
            torch.cuda.set_rng_state(cuda, self.device)

    @contextmanager
    def active(self) -> Iterator[None]:
        """Run the block on this stream's state; the global generator is as before afterwards."""
        outer = self._get()
        self._set(self.cpu_state, self.cuda_state)
        try:
            yield
        finally:
            self.cpu_state, self.cuda_state = self._get()
            self._set(*outer)
