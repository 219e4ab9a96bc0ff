description: One car drives a 4-unit lane between two parked swarms of 30 boids each, to a target just short of a third parked swarm (boid mobility alpha 0.05).
workspace: {width: 40, height: 24}
time: {duration: 150, dt: 0.01}
controller: {mode: exact}
mapping: inverse-dynamics
cars:
  - name: A
    start: [5, 12, 0.0]
    target: [29, 12, 0.0]
    gains: {tau: 0.05, varphi: 0.1, xi: 0.01, delta: [30, 2]}
swarms:
  - name: north
    radius: 0.2
    count: 30
    center: [17, 16]
    spread: 1.2
    seed: 31
    gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 1.0, alpha: 0.05}
  - name: south
    radius: 0.2
    count: 30
    center: [17, 8]
    spread: 1.2
    seed: 32
    gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 1.0, alpha: 0.05}
  - name: beyond
    radius: 0.2
    count: 12
    center: [34, 12]
    spread: 1.0
    seed: 33
    gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 1.0, alpha: 0.05}
