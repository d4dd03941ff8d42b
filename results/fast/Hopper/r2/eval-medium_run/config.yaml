data: runs/fast/Hopper/r2/medium-episodes.h5
other: runs/fast/Hopper/r2/low-episodes.h5
worlds:
- MOOD-CRL=runs/fast/Hopper/r2/models/world-crl-medium.pt
- MOOD-RL=runs/fast/Hopper/r2/models/world-rl-medium.pt
- MLP=runs/fast/Hopper/r2/models/world-mlp-medium.pt
- MLP-next=runs/fast/Hopper/r2/models/world-mlp-next-medium.pt
- MOPO=runs/fast/Hopper/r2/models/world-mopo-medium.pt
output: runs/fast/Hopper/r2/eval-medium
horizons:
- 1
- 5
- 10
- 25
- 50
starts: 500
rows: 20000
seed: 2
json: runs/fast/Hopper/r2/eval-medium.json
device: cpu
