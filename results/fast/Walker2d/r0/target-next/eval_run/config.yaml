data: runs/fast/Walker2d/r0/low-episodes.h5
other: runs/fast/Walker2d/r0/medium-episodes.h5
worlds:
- MOOD-CRL=runs/fast/Walker2d/r0/models/world-crl-low.pt
- MOOD-CRL-next=runs/fast/Walker2d/r0/target-next/world-crl-next-low.pt
output: runs/fast/Walker2d/r0/target-next/eval
horizons:
- 1
- 5
- 10
- 25
- 50
starts: 500
rows: 20000
seed: 0
json: runs/fast/Walker2d/r0/target-next/eval.json
device: auto
