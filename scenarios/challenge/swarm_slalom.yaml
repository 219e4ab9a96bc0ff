description: One car down a corridor past five sluggish swarms of 12 boids that sit alternately above and below its straight path, each reaching into it (boid mobility alpha 0.1, boid-car gain 1).
workspace: {width: 48, height: 20}
time: {duration: 150, dt: 0.01}
controller: {mode: exact}
mapping: inverse-dynamics
cars:
  - name: A
    start: [4, 10, 0.0]
    target: [44, 10, 0.0]
    gains: {tau: 0.05, varphi: 0.1, xi: 0.01, delta: [50, 2]}
swarms:
  - {name: s1, radius: 0.2, count: 12, center: [12, 11.6], spread: 1.0, seed: 71,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 1.0, alpha: 0.1}}
  - {name: s2, radius: 0.2, count: 12, center: [18, 8.4], spread: 1.0, seed: 72,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 1.0, alpha: 0.1}}
  - {name: s3, radius: 0.2, count: 12, center: [24, 11.6], spread: 1.0, seed: 73,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 1.0, alpha: 0.1}}
  - {name: s4, radius: 0.2, count: 12, center: [30, 8.4], spread: 1.0, seed: 74,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 1.0, alpha: 0.1}}
  - {name: s5, radius: 0.2, count: 12, center: [36, 11.6], spread: 1.0, seed: 75,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 1.0, alpha: 0.1}}
