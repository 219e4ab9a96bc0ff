description: Four cars drive towards the centre among 20 swarms of 50 boids (1000 boids, interaction_radius cut-off).
workspace: {width: 100, height: 100}
time: {duration: 150, dt: 0.01, record_period: 0.1}
controller: {mode: exact, interaction_radius: 2.0}
mapping: inverse-dynamics
cars:
  - name: A
    start: [14, 50, 0.0]
    target: [34, 50, 0.0]
    gains: {delta: [26, 2]}
  - name: B
    start: [86, 50, 3.1416]
    target: [66, 50, 3.1416]
    gains: {delta: [26, 2]}
  - name: C
    start: [50, 14, 1.5708]
    target: [50, 34, 1.5708]
    gains: {delta: [26, 2]}
  - name: D
    start: [50, 86, -1.5708]
    target: [50, 66, -1.5708]
    gains: {delta: [26, 2]}
swarms:
  - {name: s00, radius: 0.15, count: 50, center: [15, 15], spread: 2.5, seed: 1,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s01, radius: 0.15, count: 50, center: [15, 32], spread: 2.5, seed: 2,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s02, radius: 0.15, count: 50, center: [15, 68], spread: 2.5, seed: 3,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s03, radius: 0.15, count: 50, center: [15, 85], spread: 2.5, seed: 4,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s04, radius: 0.15, count: 50, center: [32, 15], spread: 2.5, seed: 5,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s05, radius: 0.15, count: 50, center: [32, 32], spread: 2.5, seed: 6,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s06, radius: 0.15, count: 50, center: [32, 68], spread: 2.5, seed: 7,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s07, radius: 0.15, count: 50, center: [32, 85], spread: 2.5, seed: 8,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s08, radius: 0.15, count: 50, center: [68, 15], spread: 2.5, seed: 9,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s09, radius: 0.15, count: 50, center: [68, 32], spread: 2.5, seed: 10,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s10, radius: 0.15, count: 50, center: [68, 68], spread: 2.5, seed: 11,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s11, radius: 0.15, count: 50, center: [68, 85], spread: 2.5, seed: 12,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s12, radius: 0.15, count: 50, center: [85, 15], spread: 2.5, seed: 13,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s13, radius: 0.15, count: 50, center: [85, 32], spread: 2.5, seed: 14,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s14, radius: 0.15, count: 50, center: [85, 68], spread: 2.5, seed: 15,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s15, radius: 0.15, count: 50, center: [85, 85], spread: 2.5, seed: 16,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s16, radius: 0.15, count: 50, center: [42, 58], spread: 2.5, seed: 17,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s17, radius: 0.15, count: 50, center: [58, 42], spread: 2.5, seed: 18,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s18, radius: 0.15, count: 50, center: [42, 42], spread: 2.5, seed: 19,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
  - {name: s19, radius: 0.15, count: 50, center: [58, 58], spread: 2.5, seed: 20,
     gains: {gamma: 0.05, eta: 0.1, beta: 0.1, sigma: 0.1, alpha: 1.0}}
