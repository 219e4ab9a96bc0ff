description: One car crosses a dense, sluggish swarm of 50 small boids sitting on its straight path (boid mobility alpha 0.3, boid-car gain 1).
workspace: {width: 40, height: 24}
time: {duration: 120, dt: 0.01}
controller: {mode: exact}
mapping: inverse-dynamics
cars:
  - name: A
    start: [8, 12, 0.0]
    target: [32, 12, 0.0]
    gains: {tau: 0.05, varphi: 0.1, xi: 0.01, delta: [25, 2]}
swarms:
  - name: bees
    radius: 0.2
    count: 50
    center: [20, 12]
    spread: 1.8
    seed: 13
    gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 1.0, alpha: 0.3}
