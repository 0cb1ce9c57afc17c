# A lawn-mower pattern: 6 m stripes 1 m apart, untimed (timed within the limits).
points:
  - {x: 0.2, y: 0.0}
  - {x: 6.2, y: 0.0}
  - {x: 6.2, y: 1.0}
  - {x: 0.2, y: 1.0}
  - {x: 0.2, y: 2.0}
  - {x: 6.2, y: 2.0}
  - {x: 6.2, y: 3.0}
  - {x: 0.2, y: 3.0}
