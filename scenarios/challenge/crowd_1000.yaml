description: Ten cars drive 28 units along five lanes among 20 swarms of 50 boids (1000 boids, interaction_radius cut-off), five eastbound and five westbound.
workspace: {width: 80, height: 80}
time: {duration: 120, dt: 0.01, record_period: 0.1}
controller: {mode: exact, interaction_radius: 2.0}
mapping: inverse-dynamics
cars:
  - {name: A, start: [6, 12, 0.0], target: [34, 12, 0.0], gains: {delta: [26, 2]}}
  - {name: B, start: [6, 26, 0.0], target: [34, 26, 0.0], gains: {delta: [26, 2]}}
  - {name: C, start: [6, 40, 0.0], target: [34, 40, 0.0], gains: {delta: [26, 2]}}
  - {name: D, start: [6, 54, 0.0], target: [34, 54, 0.0], gains: {delta: [26, 2]}}
  - {name: E, start: [6, 68, 0.0], target: [34, 68, 0.0], gains: {delta: [26, 2]}}
  - {name: F, start: [74, 12, 3.1416], target: [46, 12, 3.1416], gains: {delta: [26, 2]}}
  - {name: G, start: [74, 26, 3.1416], target: [46, 26, 3.1416], gains: {delta: [26, 2]}}
  - {name: H, start: [74, 40, 3.1416], target: [46, 40, 3.1416], gains: {delta: [26, 2]}}
  - {name: I, start: [74, 54, 3.1416], target: [46, 54, 3.1416], gains: {delta: [26, 2]}}
  - {name: J, start: [74, 68, 3.1416], target: [46, 68, 3.1416], gains: {delta: [26, 2]}}
swarms:
  - {name: s01, radius: 0.15, count: 50, center: [16, 19], spread: 2.0, seed: 1,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s02, radius: 0.15, count: 50, center: [28, 19], spread: 2.0, seed: 2,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s03, radius: 0.15, count: 50, center: [40, 19], spread: 2.0, seed: 3,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s04, radius: 0.15, count: 50, center: [52, 19], spread: 2.0, seed: 4,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s05, radius: 0.15, count: 50, center: [64, 19], spread: 2.0, seed: 5,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s06, radius: 0.15, count: 50, center: [16, 33], spread: 2.0, seed: 6,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s07, radius: 0.15, count: 50, center: [28, 33], spread: 2.0, seed: 7,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s08, radius: 0.15, count: 50, center: [40, 33], spread: 2.0, seed: 8,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s09, radius: 0.15, count: 50, center: [52, 33], spread: 2.0, seed: 9,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s10, radius: 0.15, count: 50, center: [64, 33], spread: 2.0, seed: 10,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s11, radius: 0.15, count: 50, center: [16, 47], spread: 2.0, seed: 11,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s12, radius: 0.15, count: 50, center: [28, 47], spread: 2.0, seed: 12,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s13, radius: 0.15, count: 50, center: [40, 47], spread: 2.0, seed: 13,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s14, radius: 0.15, count: 50, center: [52, 47], spread: 2.0, seed: 14,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s15, radius: 0.15, count: 50, center: [64, 47], spread: 2.0, seed: 15,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s16, radius: 0.15, count: 50, center: [16, 61], spread: 2.0, seed: 16,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s17, radius: 0.15, count: 50, center: [28, 61], spread: 2.0, seed: 17,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s18, radius: 0.15, count: 50, center: [40, 61], spread: 2.0, seed: 18,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s19, radius: 0.15, count: 50, center: [52, 61], spread: 2.0, seed: 19,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s20, radius: 0.15, count: 50, center: [64, 61], spread: 2.0, seed: 20,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
