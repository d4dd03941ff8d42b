data: runs/fast/Hopper/r1/medium-episodes.h5
other: runs/fast/Hopper/r1/low-episodes.h5
worlds:
- MOOD-CRL=runs/fast/Hopper/r1/models/world-crl-medium.pt
- MOOD-RL=runs/fast/Hopper/r1/models/world-rl-medium.pt
- MLP=runs/fast/Hopper/r1/models/world-mlp-medium.pt
- MLP-next=runs/fast/Hopper/r1/models/world-mlp-next-medium.pt
- MOPO=runs/fast/Hopper/r1/models/world-mopo-medium.pt
output: runs/fast/Hopper/r1/eval-medium
horizons:
- 1
- 5
- 10
- 25
- 50
starts: 500
rows: 20000
seed: 1
json: runs/fast/Hopper/r1/eval-medium.json
device: cpu
