description: Two cars whose straight paths cross at right angles, with a swarm of 10 boids beside the crossing.
workspace: {width: 50, height: 50}
time: {duration: 150, dt: 0.01}
controller: {mode: exact}
mapping: inverse-dynamics
cars:
  - name: A
    start: [7, 25, 0.0]
    target: [42, 25, 0.0]
    gains: {tau: 0.05, varphi: 0.1, xi: 0.01, delta: 25}
  - name: B
    start: [25, 6, 1.5708]
    target: [25, 42, 1.5708]
    gains: {tau: 0.05, varphi: 0.1, xi: 0.01, delta: 25}
swarms:
  - name: bees
    radius: 0.3
    count: 10
    center: [33, 31]
    spread: 1.5
    seed: 3
    gains: {gamma: 0.01, eta: 0.1, beta: 0.1, sigma: 20, alpha: 1.0}
