description: One car drives 16 units past a swarm of 12 boids sitting on its straight path (the paper's setting).
workspace: {width: 40, height: 20}
time: {duration: 120, dt: 0.01}
controller: {mode: exact}
mapping: inverse-dynamics
cars:
  - name: A
    start: [12, 10, 0.0]
    target: [28, 10, 0.0]
    length: 1.6
    width: 1.2
    clearance: [0.1, 0.05]
    v_max: 1.0
    phi_max: 0.785
    mass: 1.0
    target_tolerance: 0.5
    gains: {tau: 0.05, varphi: 0.1, xi: 0.01, delta: [20, 2]}
swarms:
  - name: bees
    radius: 0.3
    count: 12
    center: [20, 11]
    spread: 1.5
    seed: 7
    gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 2, alpha: 1.0}
