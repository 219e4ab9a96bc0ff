description: Two cars pass each other in opposite directions along a corridor strung with three sluggish swarms of 15 boids (boid mobility alpha 0.3, boid-car gain 1).
workspace: {width: 44, height: 24}
time: {duration: 150, dt: 0.01}
controller: {mode: exact}
mapping: inverse-dynamics
cars:
  - name: A
    start: [4, 10.5, 0.0]
    target: [40, 10.5, 0.0]
    gains: {tau: 0.05, varphi: 0.1, xi: 0.01, delta: [45, 2]}
  - name: B
    start: [40, 13.5, 3.1416]
    target: [4, 13.5, 3.1416]
    gains: {tau: 0.05, varphi: 0.1, xi: 0.01, delta: [45, 2]}
swarms:
  - name: west
    radius: 0.2
    count: 15
    center: [15, 12]
    spread: 1.0
    seed: 61
    gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 1.0, alpha: 0.3}
  - name: middle
    radius: 0.2
    count: 15
    center: [22, 12]
    spread: 1.0
    seed: 62
    gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 1.0, alpha: 0.3}
  - name: east
    radius: 0.2
    count: 15
    center: [29, 12]
    spread: 1.0
    seed: 63
    gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 1.0, alpha: 0.3}
