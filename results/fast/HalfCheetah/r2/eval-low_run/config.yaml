data: runs/fast/HalfCheetah/r2/low-episodes.h5
other: runs/fast/HalfCheetah/r2/medium-episodes.h5
worlds:
- MOOD-CRL=runs/fast/HalfCheetah/r2/models/world-crl-low.pt
- MOOD-RL=runs/fast/HalfCheetah/r2/models/world-rl-low.pt
- MLP=runs/fast/HalfCheetah/r2/models/world-mlp-low.pt
- MLP-next=runs/fast/HalfCheetah/r2/models/world-mlp-next-low.pt
- MOPO=runs/fast/HalfCheetah/r2/models/world-mopo-low.pt
output: runs/fast/HalfCheetah/r2/eval-low
horizons:
- 1
- 5
- 10
- 25
- 50
starts: 500
rows: 20000
seed: 2
json: runs/fast/HalfCheetah/r2/eval-low.json
device: cpu
