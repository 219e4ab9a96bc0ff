description: One car drives 20 units between two swarms (8 boids each, of two sizes) that both clear its path.
workspace: {width: 40, height: 24}
time: {duration: 150, dt: 0.01}
controller: {mode: exact}
mapping: inverse-dynamics
cars:
  - name: A
    start: [10, 12, 0.0]
    target: [30, 12, 0.0]
    gains: {tau: 0.05, varphi: 0.1, xi: 0.01, delta: [25, 2]}
swarms:
  - name: bees
    radius: 0.3
    count: 8
    center: [17, 13.2]
    spread: 1.0
    seed: 11
    gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 2, alpha: 1.0}
  - name: wasps
    radius: 0.4
    count: 8
    center: [23, 10.8]
    spread: 1.0
    seed: 12
    gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 2, alpha: 1.0}
