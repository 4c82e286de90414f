format: uncertnav-world
version: 1
name: teaching_room
description: A 10 x 8 m room with a glass partition, a table, a bench and an open shelf; for teaching.
start: {xy: [1.5, 1.5], yaw_deg: 0}
goals:
  - {name: door, xy: [1.5, 6.5]}
  - {name: window, xy: [8.5, 6.5]}
  - {name: corner, xy: [8.5, 1.5]}
obstacles:
  - {kind: wall, points: [[0, 0], [10, 0], [10, 8], [0, 8], [0, 0]], thickness: 0.2}
  - {kind: glass, points: [[5, 0.1], [5, 5]], mullion_spacing: 1.6}
  - {kind: table, center: [2.5, 4.0], size: [1.6, 0.8], yaw_deg: 0}
  - {kind: bench, center: [7.5, 4.0], size: [1.5, 0.4], yaw_deg: 90}
  - {kind: shelf, center: [8.0, 7.5], size: [1.2, 0.4]}
  - {kind: block, polygon: [[3.5, 6.8], [4.1, 6.8], [4.1, 7.4], [3.5, 7.4]], height: 2.5}
