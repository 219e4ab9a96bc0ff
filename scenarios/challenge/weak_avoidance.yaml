description: One car drives through a swarm of 15 boids on its path that barely avoid cars (boid-car gain 0.1 instead of 2); the car must do the avoiding.
workspace: {width: 40, height: 20}
time: {duration: 120, dt: 0.01}
controller: {mode: exact}
mapping: inverse-dynamics
cars:
  - name: A
    start: [10, 10, 0.0]
    target: [30, 10, 0.0]
    gains: {tau: 0.05, varphi: 0.1, xi: 0.01, delta: [20, 2]}
swarms:
  - name: bees
    radius: 0.3
    count: 15
    center: [20, 10.5]
    spread: 1.5
    seed: 7
    gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}
