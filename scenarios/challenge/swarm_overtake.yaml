description: Two cars in one lane, the one behind bound beyond the other's target, so it must pass it, between two sluggish swarms of 15 boids on either side of the lane (boid mobility alpha 0.2, boid-car gain 1).
workspace: {width: 44, height: 20}
time: {duration: 150, dt: 0.01}
controller: {mode: exact}
mapping: inverse-dynamics
cars:
  - name: A
    start: [4, 10, 0.0]
    target: [40, 10, 0.0]
    gains: {tau: 0.05, varphi: 0.1, xi: 0.01, delta: [45, 2]}
  - name: B
    start: [10, 10, 0.0]
    target: [30, 10, 0.0]
    gains: {tau: 0.05, varphi: 0.1, xi: 0.01, delta: [45, 2]}
swarms:
  - {name: upper, radius: 0.2, count: 15, center: [20, 12.5], spread: 1.0, seed: 91,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 1.0, alpha: 0.2}}
  - {name: lower, radius: 0.2, count: 15, center: [25, 7.5], spread: 1.0, seed: 92,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 1.0, alpha: 0.2}}
