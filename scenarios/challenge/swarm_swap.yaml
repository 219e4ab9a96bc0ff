description: Two cars swap ends head on through a sluggish swarm of 40 boids between them (boid mobility alpha 0.3, boid-car gain 1).
workspace: {width: 44, height: 24}
time: {duration: 150, dt: 0.01}
controller: {mode: exact}
mapping: inverse-dynamics
cars:
  - name: A
    start: [6, 12, 0.0]
    target: [38, 12, 0.0]
    gains: {tau: 0.05, varphi: 0.1, xi: 0.01, delta: [40, 2]}
  - name: B
    start: [38, 12, 3.1416]
    target: [6, 12, 3.1416]
    gains: {tau: 0.05, varphi: 0.1, xi: 0.01, delta: [40, 2]}
swarms:
  - name: bees
    radius: 0.2
    count: 40
    center: [22, 12]
    spread: 1.8
    seed: 41
    gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 1.0, alpha: 0.3}
