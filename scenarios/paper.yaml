name: paper
description: The paper's Figs. 2-5 - a car crosses the workspace through a swarm of 20 boids that moves out of its way, 500 time units.
workspace: {width: 60, height: 40}
time: {duration: 500, dt: 0.01, record_period: 0.1}
controller: {mode: exact}
mapping: inverse-dynamics
cars:
  - name: A
    start: [8, 20, 0.0]
    target: [52, 20, 0.0]
    length: 1.6
    width: 1.2
    clearance: [0.1, 0.05]
    v_max: 1.0
    phi_max: 0.785
    mass: 1.0
    target_tolerance: 0.5
    gains: {tau: 0.05, varphi: 0.1, xi: 0.01, delta: [55, 2]}
swarms:
  - name: bees
    radius: 0.3
    count: 20
    center: [30, 20.5]
    spread: 2.0
    seed: 7
    gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 2, alpha: 1.0}
