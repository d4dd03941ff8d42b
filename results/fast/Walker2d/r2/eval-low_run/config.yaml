data: runs/fast/Walker2d/r2/low-episodes.h5
other: runs/fast/Walker2d/r2/medium-episodes.h5
worlds:
- MOOD-CRL=runs/fast/Walker2d/r2/models/world-crl-low.pt
- MOOD-RL=runs/fast/Walker2d/r2/models/world-rl-low.pt
- MLP=runs/fast/Walker2d/r2/models/world-mlp-low.pt
- MLP-next=runs/fast/Walker2d/r2/models/world-mlp-next-low.pt
- MOPO=runs/fast/Walker2d/r2/models/world-mopo-low.pt
output: runs/fast/Walker2d/r2/eval-low
horizons:
- 1
- 5
- 10
- 25
- 50
starts: 500
rows: 20000
seed: 2
json: runs/fast/Walker2d/r2/eval-low.json
device: cpu
