"""Environments: what mood knows of each env, the real gymnasium envs behind a batch protocol, rollouts, the grid."""

__all__: list[str] = []
