"""A world checkpoint with a support box added, without refitting: what ``fit-mapper --state-box MARGIN`` writes.

    python scripts/with_state_box.py WORLD.pt TRAIN.h5 MARGIN -o OUT.pt

The box is a function of the training split alone (its range of next states, widened by MARGIN times it on each
side: :class:`mood_cli.models.worlds.base.StateBox`) and the fit never sees it, so the weights are those of a
fit with ``--state-box MARGIN``; only the stored one-step errors are the original fit's. Used to measure box
margins on worlds already fitted (``docs/model_accuracy.md``). The output records the margin and the data's hash.
"""

from __future__ import annotations

import argparse
import sys

from mood_cli.core.artifacts import load_checkpoint, save_checkpoint, sha256_file
from mood_cli.data.datasets import load_dataset
from mood_cli.models.worlds.base import StateBox


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("world")
    ap.add_argument("data", help="the world's training split")
    ap.add_argument("margin", type=float)
    ap.add_argument("-o", "--output", required=True)
    args = ap.parse_args(argv)
    blob = load_checkpoint(args.world, "world")
    if blob.get("data_sha256") != sha256_file(args.data):
        print(f"error: {args.world} was not fitted on {args.data}: pass its training split", file=sys.stderr)
        return 2
    box = StateBox.from_data(load_dataset(args.data).next_observations, args.margin)
    blob["state_box"] = box.to_checkpoint()
    blob["provenance"]["config"]["state_box"] = str(args.margin)
    blob["provenance"]["state_box_added_by"] = "scripts/with_state_box.py"
    save_checkpoint(args.output, "world", blob)
    return 0


if __name__ == "__main__":
    sys.exit(main())
