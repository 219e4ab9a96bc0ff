description: Four cars cross a plaza to the opposite sides at once, through one swarm of 25 boids parked on the crossing point (boid mobility alpha 0.3, boid-car gain 1).
workspace: {width: 40, height: 40}
time: {duration: 200, dt: 0.01}
controller: {mode: exact}
mapping: inverse-dynamics
cars:
  - name: A
    start: [6, 20, 0.0]
    target: [34, 20, 0.0]
    gains: {tau: 0.05, varphi: 0.1, xi: 0.01, delta: [40, 2]}
  - name: B
    start: [34, 20, 3.1416]
    target: [6, 20, 3.1416]
    gains: {tau: 0.05, varphi: 0.1, xi: 0.01, delta: [40, 2]}
  - name: C
    start: [20, 6, 1.5708]
    target: [20, 34, 1.5708]
    gains: {tau: 0.05, varphi: 0.1, xi: 0.01, delta: [40, 2]}
  - name: D
    start: [20, 34, -1.5708]
    target: [20, 6, -1.5708]
    gains: {tau: 0.05, varphi: 0.1, xi: 0.01, delta: [40, 2]}
swarms:
  - name: crowd
    radius: 0.2
    count: 25
    center: [20, 20]
    spread: 1.5
    seed: 81
    gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 1.0, alpha: 0.3}
