# Third-floor office (validation world, the paper's "Val3F"): a 48 x 30 m open-plan office unlike the
# university floor: a lobby behind a glass wall, a lift core, rows of bench desks, glass meeting rooms along
# the north facade and in the south-east corner, a kitchen, a lounge with benches. Format: worlds/README.md.
format: uncertnav-world
version: 1
name: office_floor3
description: >-
  Open-plan office floor, 48 x 30 m: lobby behind a glass wall, lift core, bench desks in rows, glass meeting
  rooms, kitchen, lounge; 13 goals.
start: {xy: [7.0, 3.5], yaw_deg: 0}
goals:
  - {name: lobby_entrance, xy: [2.0, 3.0]}
  - {name: reception, xy: [3.5, 12.2]}
  - {name: core_hall, xy: [10.0, 18.0]}
  - {name: office_nw, xy: [6.0, 26.0]}
  - {name: meeting_a, xy: [15.0, 25.5]}
  - {name: meeting_c, xy: [27.0, 28.6]}
  - {name: kitchen, xy: [33.0, 25.5]}
  - {name: office_ne, xy: [45.0, 26.5]}
  - {name: lounge, xy: [43.0, 15.0]}
  - {name: glass_meeting_room, xy: [44.0, 5.5]}
  - {name: open_plan_sw, xy: [19.5, 6.5]}
  - {name: open_plan_centre, xy: [25.5, 17.5]}
  - {name: open_plan_east, xy: [38.0, 12.0]}
obstacles:
  # --- shell: 48 x 30 m ---
  - {kind: wall, points: [[0, 0], [48, 0], [48, 30], [0, 30], [0, 0]], thickness: 0.3, height: 3}
  # --- lobby x 0..12, y 0..14: glass wall onto the open-plan office with a 2 m opening ---
  - {kind: glass, points: [[12, 0], [12, 5]]}
  - {kind: glass, points: [[12, 7], [12, 14]]}
  - {kind: wall, points: [[0, 14], [8.5, 14]]}
  - {kind: wall, points: [[10, 14], [12, 14]]}
  # --- lift and stair core in a hall x 0..12, y 14..22 that opens east onto the office ---
  - {kind: block, polygon: [[2, 15.8], [8, 15.8], [8, 20.4], [2, 20.4]], height: 3, material: concrete}
  - {kind: wall, points: [[0, 22], [9.5, 22]]}
  - {kind: wall, points: [[10.5, 22], [12, 22]]}
  - {kind: block, polygon: [[11.75, 17.75], [12.25, 17.75], [12.25, 18.25], [11.75, 18.25]], height: 3, material: concrete}
  # --- north-west office x 0..12, y 22..30 ---
  - {kind: wall, points: [[12, 22], [12, 30]]}
  # --- north band y 24..30: three glass meeting rooms, a kitchen, two offices ---
  - {kind: glass, points: [[12, 24], [16.6, 24]]}
  - {kind: wall, points: [[17.6, 24], [18, 24]]}
  - {kind: glass, points: [[18, 24], [22.6, 24]]}
  - {kind: wall, points: [[23.6, 24], [24, 24]]}
  - {kind: glass, points: [[24, 24], [28.6, 24]]}
  - {kind: wall, points: [[29.6, 24], [30, 24]]}
  - {kind: wall, points: [[30, 24], [30.4, 24]]}
  - {kind: wall, points: [[31.4, 24], [36.4, 24]]}
  - {kind: wall, points: [[37.4, 24], [42.4, 24]]}
  - {kind: wall, points: [[43.4, 24], [48, 24]]}
  - {kind: wall, points: [[18, 24], [18, 30]]}
  - {kind: wall, points: [[24, 24], [24, 30]]}
  - {kind: wall, points: [[30, 24], [30, 30]]}
  - {kind: wall, points: [[36, 24], [36, 30]]}
  - {kind: wall, points: [[42, 24], [42, 30]]}
  # --- glass meeting room x 40..48, y 0..7, door in its north wall ---
  - {kind: glass, points: [[40, 0], [40, 7], [43.8, 7]]}
  - {kind: glass, points: [[44.9, 7], [48, 7]]}
  # --- open-plan office x 12..40: bench desks (4 seats, 3.2 x 1.6 m) in rows, pillars on the centre aisle ---
  - {kind: table, center: [16.5, 4], size: [3.2, 1.6], yaw_deg: 0}
  - {kind: table, center: [22.5, 4], size: [3.2, 1.6], yaw_deg: 0}
  - {kind: table, center: [28.5, 4], size: [3.2, 1.6], yaw_deg: 0}
  - {kind: table, center: [34.5, 4], size: [3.2, 1.6], yaw_deg: 0}
  - {kind: table, center: [16.5, 9], size: [3.2, 1.6], yaw_deg: 0}
  - {kind: table, center: [22.5, 9], size: [3.2, 1.6], yaw_deg: 0}
  - {kind: table, center: [28.5, 9], size: [3.2, 1.6], yaw_deg: 0}
  - {kind: table, center: [34.5, 9], size: [3.2, 1.6], yaw_deg: 0}
  - {kind: table, center: [16.5, 15], size: [3.2, 1.6], yaw_deg: 0}
  - {kind: table, center: [22.5, 15], size: [3.2, 1.6], yaw_deg: 0}
  - {kind: table, center: [28.5, 15], size: [3.2, 1.6], yaw_deg: 0}
  - {kind: table, center: [34.5, 15], size: [3.2, 1.6], yaw_deg: 0}
  - {kind: table, center: [16.5, 20], size: [3.2, 1.6], yaw_deg: 0}
  - {kind: table, center: [22.5, 20], size: [3.2, 1.6], yaw_deg: 0}
  - {kind: table, center: [28.5, 20], size: [3.2, 1.6], yaw_deg: 0}
  - {kind: block, polygon: [[19.25, 11.75], [19.75, 11.75], [19.75, 12.25], [19.25, 12.25]], height: 3, material: concrete}
  - {kind: block, polygon: [[25.25, 11.75], [25.75, 11.75], [25.75, 12.25], [25.25, 12.25]], height: 3, material: concrete}
  - {kind: block, polygon: [[31.25, 11.75], [31.75, 11.75], [31.75, 12.25], [31.25, 12.25]], height: 3, material: concrete}
  - {kind: shelf, center: [34.5, 20.5], size: [2.4, 0.45], yaw_deg: 0}
  - {kind: shelf, center: [34.5, 19.3], size: [2.4, 0.45], yaw_deg: 0}
  - {kind: block, polygon: [[38.6, 22.9], [39.8, 22.9], [39.8, 23.6], [38.6, 23.6]], height: 1.2, material: metal}
  # --- lobby: reception counter, benches along the facade and back to back in the middle, a planter ---
  - {kind: block, polygon: [[2, 10], [5.5, 10], [5.5, 10.8], [2, 10.8]], height: 1.1, material: wood}
  - {kind: bench, center: [3.5, 0.45], size: [2, 0.5], yaw_deg: 0}
  - {kind: bench, center: [8, 0.45], size: [2, 0.5], yaw_deg: 0}
  - {kind: bench, center: [5.5, 6], size: [2, 0.45], yaw_deg: 0}
  - {kind: bench, center: [5.5, 6.6], size: [2, 0.45], yaw_deg: 0}
  - {kind: bench, center: [0.45, 8], size: [1.6, 0.45], yaw_deg: 90}
  - {kind: block, polygon: [[9.5, 9.5], [10.3, 9.5], [10.3, 10.3], [9.5, 10.3]], height: 0.8, material: concrete}
  # --- core hall: benches by the core ---
  - {kind: bench, center: [5, 15.3], size: [2, 0.45], yaw_deg: 0}
  # --- north-west office: desks and shelves ---
  - {kind: table, center: [3, 28.8], size: [1.6, 0.8], yaw_deg: 0}
  - {kind: table, center: [8, 28.8], size: [1.6, 0.8], yaw_deg: 0}
  - {kind: shelf, center: [11.55, 26], size: [2, 0.4], yaw_deg: 90}
  # --- meeting rooms and kitchen ---
  - {kind: table, center: [15, 27.2], size: [2, 1.2], yaw_deg: 0}
  - {kind: table, center: [21, 27.2], size: [2, 1.3], yaw_deg: 0}
  - {kind: table, center: [27, 27], size: [1.8, 0.9], yaw_deg: 0}
  - {kind: block, polygon: [[31, 29.2], [35.5, 29.2], [35.5, 29.85], [31, 29.85]], height: 0.9, material: wood}
  - {kind: table, center: [32, 26.6], size: [0.7, 0.7], yaw_deg: 0}
  - {kind: table, center: [34.3, 26.6], size: [0.7, 0.7], yaw_deg: 0}
  - {kind: table, center: [45, 28.5], size: [1.4, 0.7], yaw_deg: 0}
  - {kind: table, center: [39, 28.5], size: [1.4, 0.7], yaw_deg: 0}
  # --- glass meeting room: a table; lounge x 40..48, y 7..24: benches, bistro tables, a shelf ---
  - {kind: table, center: [44, 3.5], size: [2, 1], yaw_deg: 0}
  - {kind: bench, center: [47.5, 12], size: [1.8, 0.45], yaw_deg: 90}
  - {kind: bench, center: [47.5, 17], size: [1.8, 0.45], yaw_deg: 90}
  - {kind: table, center: [45.5, 12], size: [0.8, 0.8], yaw_deg: 0}
  - {kind: table, center: [45.5, 17], size: [0.8, 0.8], yaw_deg: 0}
  - {kind: bench, center: [43.5, 21], size: [1.8, 0.45], yaw_deg: 0}
  - {kind: shelf, center: [42, 23.45], size: [2, 0.4], yaw_deg: 0}
