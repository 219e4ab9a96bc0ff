description: One car drives the diagonal of the workspace through three sluggish swarms of 20 boids strung along it (boid mobility alpha 0.3, boid-car gain 1).
workspace: {width: 40, height: 40}
time: {duration: 150, dt: 0.01}
controller: {mode: exact}
mapping: inverse-dynamics
cars:
  - name: A
    start: [4, 4, 0.7854]
    target: [36, 36, 0.7854]
    gains: {tau: 0.05, varphi: 0.1, xi: 0.01, delta: [57, 2]}
swarms:
  - name: first
    radius: 0.2
    count: 20
    center: [12.5, 11.5]
    spread: 1.2
    seed: 51
    gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 1.0, alpha: 0.3}
  - name: second
    radius: 0.2
    count: 20
    center: [19.5, 20.5]
    spread: 1.2
    seed: 52
    gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 1.0, alpha: 0.3}
  - name: third
    radius: 0.2
    count: 20
    center: [28.5, 27.5]
    spread: 1.2
    seed: 53
    gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 1.0, alpha: 0.3}
