description: Four cars cross through the centre of the workspace to the opposite sides at once, a swarm of 8 boids off one corner of the crossing.
workspace: {width: 40, height: 40}
time: {duration: 200, dt: 0.01}
controller: {mode: exact}
mapping: inverse-dynamics
cars:
  - name: A
    start: [8, 20, 0.0]
    target: [32, 20, 0.0]
    gains: {delta: [32, 2]}
  - name: B
    start: [32, 20, 3.1416]
    target: [8, 20, 3.1416]
    gains: {delta: [32, 2]}
  - name: C
    start: [20, 8, 1.5708]
    target: [20, 32, 1.5708]
    gains: {delta: [32, 2]}
  - name: D
    start: [20, 32, -1.5708]
    target: [20, 8, -1.5708]
    gains: {delta: [32, 2]}
swarms:
  - name: bees
    radius: 0.3
    count: 8
    center: [26, 26]
    spread: 1.0
    seed: 9
    gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 2, alpha: 1.0}
