description: One car must pass between two swarms of 20 boids whose gap (about 2 units) is narrower than its protective disk (2.2) and that barely avoid cars (boid-car gain 0.1).
workspace: {width: 40, height: 20}
time: {duration: 120, dt: 0.01}
controller: {mode: exact}
mapping: inverse-dynamics
cars:
  - name: A
    start: [8, 10, 0.0]
    target: [32, 10, 0.0]
    gains: {tau: 0.05, varphi: 0.1, xi: 0.01, delta: [25, 2]}
swarms:
  - name: upper
    radius: 0.25
    count: 20
    center: [20, 12.4]
    spread: 0.6
    seed: 21
    gains: {gamma: 0.1, eta: 0.1, beta: 0.05, sigma: 0.1, alpha: 1.0}
  - name: lower
    radius: 0.25
    count: 20
    center: [20, 7.6]
    spread: 0.6
    seed: 22
    gains: {gamma: 0.1, eta: 0.1, beta: 0.05, sigma: 0.1, alpha: 1.0}
