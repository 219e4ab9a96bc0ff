description: One car drives between two swarms (8 boids each) that must both clear its path.
workspace: {width: 50, height: 24}
time: {duration: 150, dt: 0.01}
controller: {mode: exact}
mapping: inverse-dynamics
cars:
  - name: A
    start: [6, 12, 0.0]
    target: [38, 12, 0.0]
    gains: {tau: 0.05, varphi: 0.1, xi: 0.01, delta: 10}
swarms:
  - name: bees
    radius: 0.3
    count: 8
    center: [17, 13.5]
    spread: 1.2
    seed: 11
    gains: {gamma: 0.01, eta: 0.1, beta: 0.1, sigma: 20, alpha: 1.0}
  - name: wasps
    radius: 0.4
    count: 8
    center: [27, 10.5]
    spread: 1.2
    seed: 12
    gains: {gamma: 0.01, eta: 0.1, beta: 0.1, sigma: 20, alpha: 1.0}
