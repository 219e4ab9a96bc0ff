description: Two cars swap places head-on along one line (a swarm of 6 boids beside the meeting point); symmetric, so a controller must break the tie to pass.
workspace: {width: 30, height: 14}
time: {duration: 200, dt: 0.01}
controller: {mode: exact}
mapping: inverse-dynamics
cars:
  - name: A
    start: [6, 7, 0.0]
    target: [24, 7, 0.0]
    gains: {tau: 0.05, varphi: 0.1, xi: 0.01, delta: [25, 2]}
  - name: B
    start: [24, 7, 3.1416]
    target: [6, 7, 3.1416]
    gains: {tau: 0.05, varphi: 0.1, xi: 0.01, delta: [25, 2]}
swarms:
  - name: bees
    radius: 0.3
    count: 6
    center: [15, 11]
    spread: 0.8
    seed: 5
    gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 2, alpha: 1.0}
