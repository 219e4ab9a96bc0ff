description: Two cars cross at right angles through a dense, sluggish swarm of 60 small boids sitting on the crossing (boid mobility alpha 0.3, boid-car gain 1).
workspace: {width: 40, height: 40}
time: {duration: 150, dt: 0.01}
controller: {mode: exact}
mapping: inverse-dynamics
cars:
  - name: A
    start: [6, 20, 0.0]
    target: [34, 20, 0.0]
    gains: {tau: 0.05, varphi: 0.1, xi: 0.01, delta: [36, 2]}
  - name: B
    start: [20, 6, 1.5708]
    target: [20, 34, 1.5708]
    gains: {tau: 0.05, varphi: 0.1, xi: 0.01, delta: [36, 2]}
swarms:
  - name: bees
    radius: 0.2
    count: 60
    center: [20, 20]
    spread: 2.0
    seed: 21
    gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 1.0, alpha: 0.3}
