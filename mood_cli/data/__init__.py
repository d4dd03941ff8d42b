"""Data sets of transitions: the HDF5 layout mood writes, D4RL files and Minari folders, read and validated."""

__all__: list[str] = []
