description: Two cars whose straight paths cross at right angles, with a swarm of 10 boids beside the crossing.
workspace: {width: 50, height: 50}
time: {duration: 180, dt: 0.01}
controller: {mode: exact}
mapping: inverse-dynamics
cars:
  - name: A
    start: [12, 25, 0.0]
    target: [36, 25, 0.0]
    gains: {tau: 0.05, varphi: 0.1, xi: 0.01, delta: [32, 2]}
  - name: B
    start: [25, 10, 1.5708]
    target: [25, 38, 1.5708]
    gains: {tau: 0.05, varphi: 0.1, xi: 0.01, delta: [36, 2]}
swarms:
  - name: bees
    radius: 0.3
    count: 10
    center: [31, 30]
    spread: 1.5
    seed: 3
    gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 2, alpha: 1.0}
