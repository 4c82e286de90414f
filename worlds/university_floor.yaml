# University floor modelled on the setting of Verdoja, Lundell, Kyrki, "Deep Network Uncertainty Maps for
# Indoor Navigation" (docs/design.md section 5): a 60 x 32 m floor with two long corridors joined by a cross corridor,
# offices with doors, a glass-walled coffee room, glass meeting rooms, a library with open shelves, an open
# study area, a lab, and tables and benches along the corridors. Six glass walls and about twenty tables and
# benches are invisible to the lidar at h* = 0.3 m; 15 goals are spread over the floor.
# Format: worlds/README.md. Units: metres, degrees.
format: uncertnav-world
version: 1
name: university_floor
description: >-
  University floor, 60 x 32 m: corridors A (south, 3 m) and B (north, 2.5 m) joined by a cross corridor;
  offices, a glass-walled coffee room, glass meeting rooms, library, study area, lab; 15 goals.
start: {xy: [29.25, 9.5], yaw_deg: 90}
goals:
  - {name: corridor_a_west, xy: [1.5, 9.5]}
  - {name: corridor_a_east, xy: [58.5, 9.5]}
  - {name: corridor_b_west, xy: [1.5, 22.25]}
  - {name: corridor_b_east, xy: [58.5, 22.25]}
  - {name: cross_corridor, xy: [29.25, 16.0]}
  - {name: coffee_room, xy: [22.0, 16.0]}
  - {name: library, xy: [5.5, 17.5]}
  - {name: study_area, xy: [36.0, 16.5]}
  - {name: meeting_room, xy: [47.0, 15.9]}
  - {name: lab, xy: [55.0, 17.0]}
  - {name: seminar_room, xy: [30.0, 5.0]}
  - {name: office_s3, xy: [16.0, 4.0]}
  - {name: office_corner_se, xy: [57.0, 4.0]}
  - {name: office_n5, xy: [19.0, 28.0]}
  - {name: meeting_room_north, xy: [33.0, 29.8]}
obstacles:
  # --- building shell: 60 x 32 m, 0.3 m concrete facade ---
  - {kind: wall, points: [[0, 0], [60, 0], [60, 32], [0, 32], [0, 0]], thickness: 0.3, height: 3}
  # --- corridor A (south main corridor, y 8..11, 3 m wide), south side: office fronts ---
  - {kind: wall, points: [[0, 8], [4.5, 8]]}
  - {kind: wall, points: [[5.5, 8], [8.5, 8]]}
  - {kind: wall, points: [[9.5, 8], [12.5, 8]]}
  - {kind: wall, points: [[13.5, 8], [16.5, 8]]}
  - {kind: wall, points: [[17.5, 8], [20.5, 8]]}
  - {kind: wall, points: [[21.5, 8], [24.5, 8]]}
  - {kind: wall, points: [[25.5, 8], [26.5, 8]]}
  - {kind: glass, points: [[27.5, 8], [32.5, 8]]}
  - {kind: wall, points: [[33.5, 8], [36.5, 8]]}
  - {kind: wall, points: [[37.5, 8], [40.5, 8]]}
  - {kind: wall, points: [[41.5, 8], [44.5, 8]]}
  - {kind: wall, points: [[45.5, 8], [48.5, 8]]}
  - {kind: wall, points: [[49.5, 8], [52.5, 8]]}
  - {kind: wall, points: [[53.5, 8], [55, 8]]}
  - {kind: wall, points: [[56, 8], [60, 8]]}
  # south offices: partitions between rooms (the 8 m room at x 26..34 is the seminar room, glass front)
  - {kind: wall, points: [[6, 0], [6, 8]]}
  - {kind: wall, points: [[10, 0], [10, 8]]}
  - {kind: wall, points: [[14, 0], [14, 8]]}
  - {kind: wall, points: [[18, 0], [18, 8]]}
  - {kind: wall, points: [[22, 0], [22, 8]]}
  - {kind: wall, points: [[26, 0], [26, 8]]}
  - {kind: wall, points: [[34, 0], [34, 8]]}
  - {kind: wall, points: [[38, 0], [38, 8]]}
  - {kind: wall, points: [[42, 0], [42, 8]]}
  - {kind: wall, points: [[46, 0], [46, 8]]}
  - {kind: wall, points: [[50, 0], [50, 8]]}
  - {kind: wall, points: [[54, 0], [54, 8]]}
  # --- corridor B (north corridor, y 21..23.5, 2.5 m wide), north side: office fronts ---
  - {kind: wall, points: [[0, 23.5], [0.5, 23.5]]}
  - {kind: wall, points: [[1.5, 23.5], [5.5, 23.5]]}
  - {kind: wall, points: [[6.5, 23.5], [9.5, 23.5]]}
  - {kind: wall, points: [[10.5, 23.5], [13.5, 23.5]]}
  - {kind: wall, points: [[14.5, 23.5], [17.5, 23.5]]}
  - {kind: wall, points: [[18.5, 23.5], [21.5, 23.5]]}
  - {kind: wall, points: [[22.5, 23.5], [25.5, 23.5]]}
  - {kind: wall, points: [[26.5, 23.5], [29.5, 23.5]]}
  - {kind: glass, points: [[30.5, 23.5], [35.5, 23.5]]}
  - {kind: wall, points: [[36.5, 23.5], [37.5, 23.5]]}
  - {kind: wall, points: [[38.5, 23.5], [41.5, 23.5]]}
  - {kind: wall, points: [[42.5, 23.5], [45.5, 23.5]]}
  - {kind: wall, points: [[46.5, 23.5], [49.5, 23.5]]}
  - {kind: wall, points: [[50.5, 23.5], [53.5, 23.5]]}
  - {kind: wall, points: [[54.5, 23.5], [60, 23.5]]}
  # north offices: partitions (x 29..37 is a meeting room with a glass front onto corridor B)
  - {kind: wall, points: [[5, 23.5], [5, 32]]}
  - {kind: wall, points: [[9, 23.5], [9, 32]]}
  - {kind: wall, points: [[13, 23.5], [13, 32]]}
  - {kind: wall, points: [[17, 23.5], [17, 32]]}
  - {kind: wall, points: [[21, 23.5], [21, 32]]}
  - {kind: wall, points: [[25, 23.5], [25, 32]]}
  - {kind: wall, points: [[29, 23.5], [29, 32]]}
  - {kind: wall, points: [[37, 23.5], [37, 32]]}
  - {kind: wall, points: [[41, 23.5], [41, 32]]}
  - {kind: wall, points: [[45, 23.5], [45, 32]]}
  - {kind: wall, points: [[49, 23.5], [49, 32]]}
  - {kind: wall, points: [[53, 23.5], [53, 32]]}
  # --- middle block, y 11..21 ---
  # library / reading room x 0..11: doors onto both corridors
  - {kind: wall, points: [[0, 11], [9.5, 11]]}
  - {kind: wall, points: [[10.5, 11], [11, 11]]}
  - {kind: wall, points: [[0, 21], [9.5, 21]]}
  - {kind: wall, points: [[10.5, 21], [11, 21]]}
  - {kind: wall, points: [[11, 11], [11, 21]]}
  # stair and lift core x 11..16
  - {kind: block, polygon: [[11, 11], [16, 11], [16, 21], [11, 21]], height: 3}
  # coffee room x 16..28: glass walls onto corridor A and the cross corridor, opaque north wall with a door
  - {kind: wall, points: [[16, 11], [16, 21]]}
  - {kind: glass, points: [[16, 11], [21.5, 11]]}
  - {kind: glass, points: [[23, 11], [28, 11], [28, 15.5]]}
  - {kind: wall, points: [[28, 17], [28, 21]]}
  - {kind: wall, points: [[16, 21], [24, 21]]}
  - {kind: wall, points: [[25, 21], [28, 21]]}
  # cross corridor x 28..30.5 links corridors A and B; its east wall has a door into the study area
  - {kind: wall, points: [[30.5, 11], [30.5, 13]]}
  - {kind: wall, points: [[30.5, 14], [30.5, 21]]}
  # open study area x 30.5..44: open onto corridor A between pillars, door onto corridor B
  - {kind: wall, points: [[30.5, 21], [35, 21]]}
  - {kind: wall, points: [[36, 21], [44, 21]]}
  - {kind: block, polygon: [[33.8, 10.8], [34.2, 10.8], [34.2, 11.2], [33.8, 11.2]], height: 3}
  - {kind: block, polygon: [[37.8, 10.8], [38.2, 10.8], [38.2, 11.2], [37.8, 11.2]], height: 3}
  - {kind: block, polygon: [[41.8, 10.8], [42.2, 10.8], [42.2, 11.2], [41.8, 11.2]], height: 3}
  # quiet booth in the study area: glass screen
  - {kind: glass, points: [[40, 20.925], [40, 17.5], [42.8, 17.5]]}
  # meeting room x 44..50, y 11..17: glass onto corridor A and the study area; storage room behind it
  - {kind: glass, points: [[44, 15.8], [44, 11], [50, 11]]}
  - {kind: wall, points: [[44, 17], [44, 21]]}
  - {kind: wall, points: [[44, 17], [50, 17]]}
  - {kind: wall, points: [[44, 21], [47, 21]]}
  - {kind: wall, points: [[48, 21], [50, 21]]}
  # lab x 50..60: doors onto both corridors
  - {kind: wall, points: [[50, 11], [50, 21]]}
  - {kind: wall, points: [[50, 11], [51, 11]]}
  - {kind: wall, points: [[52, 11], [60, 11]]}
  - {kind: wall, points: [[50, 21], [51, 21]]}
  - {kind: wall, points: [[52, 21], [60, 21]]}
  # --- furniture: tables and benches (invisible tops/seats on visible legs), open shelves, cabinets ---
  # corridor A: benches against the office fronts between doors; a table and bench by the library wall
  - {kind: bench, center: [7, 8.35], size: [1.6, 0.45], yaw_deg: 0}
  - {kind: bench, center: [19, 8.35], size: [1.6, 0.45], yaw_deg: 0}
  - {kind: bench, center: [39, 8.35], size: [1.6, 0.45], yaw_deg: 0}
  - {kind: bench, center: [51, 8.35], size: [1.6, 0.45], yaw_deg: 0}
  - {kind: table, center: [4, 10.525], size: [1.2, 0.7], yaw_deg: 0}
  - {kind: bench, center: [6.6, 10.65], size: [1.6, 0.45], yaw_deg: 0}
  # corridor B: benches against the office fronts
  - {kind: bench, center: [3.5, 23.15], size: [1.6, 0.45], yaw_deg: 0}
  - {kind: bench, center: [16, 23.15], size: [1.6, 0.45], yaw_deg: 0}
  # coffee room: a large table, two tables, bistro tables, a bench along the west wall, a kitchen counter
  - {kind: table, center: [20, 17.5], size: [2, 1.3], yaw_deg: 0}
  - {kind: table, center: [24.5, 18.5], size: [1.2, 0.8], yaw_deg: 0}
  - {kind: table, center: [24.5, 13.5], size: [1.2, 0.8], yaw_deg: 0}
  - {kind: table, center: [18.5, 13.5], size: [0.7, 0.7], yaw_deg: 0}
  - {kind: table, center: [20.5, 13.5], size: [0.7, 0.7], yaw_deg: 0}
  - {kind: bench, center: [16.35, 17.5], size: [1.6, 0.45], yaw_deg: 90}
  - {kind: block, polygon: [[17, 20.3], [21, 20.3], [21, 20.925], [17, 20.925]], height: 0.9, material: wood}
  # library: open shelves along the north wall and one free-standing, a reading table
  - {kind: shelf, center: [3, 20.7], size: [2.4, 0.4], yaw_deg: 0}
  - {kind: shelf, center: [6.5, 20.7], size: [2.4, 0.4], yaw_deg: 0}
  - {kind: shelf, center: [3, 16], size: [2.4, 0.4], yaw_deg: 0}
  - {kind: table, center: [6.5, 14], size: [1.8, 0.9], yaw_deg: 0}
  # study area: tables in a row and a bench, a shelf against the cross-corridor wall
  - {kind: table, center: [33.5, 14.5], size: [1.6, 0.8], yaw_deg: 0}
  - {kind: table, center: [33.5, 18], size: [1.6, 0.8], yaw_deg: 0}
  - {kind: table, center: [37.5, 14.5], size: [1.6, 0.8], yaw_deg: 0}
  - {kind: bench, center: [37.5, 18.5], size: [1.6, 0.45], yaw_deg: 0}
  - {kind: shelf, center: [30.8, 19], size: [1.2, 0.4], yaw_deg: 90}
  # meeting rooms: one large table each; seminar room: a table and a lectern
  - {kind: table, center: [47, 13.7], size: [2, 1.2], yaw_deg: 0}
  - {kind: table, center: [33, 27.5], size: [2, 1.3], yaw_deg: 0}
  - {kind: table, center: [30, 3], size: [2, 1], yaw_deg: 0}
  - {kind: block, polygon: [[29.6, 6.6], [30.4, 6.6], [30.4, 7.2], [29.6, 7.2]], height: 1.1, material: wood}
  # lab: a lab bench, a tall cabinet, a shelf
  - {kind: table, center: [55, 14], size: [1.6, 0.8], yaw_deg: 0}
  - {kind: block, polygon: [[59.25, 15.5], [59.85, 15.5], [59.85, 18.5], [59.25, 18.5]], height: 2, material: metal}
  - {kind: shelf, center: [56, 20.5], size: [1.6, 0.4], yaw_deg: 0}
  # offices: filing cabinets
  - {kind: block, polygon: [[6.2, 0.35], [7, 0.35], [7, 0.85], [6.2, 0.85]], height: 1.2, material: metal}
  - {kind: block, polygon: [[14.2, 0.35], [15, 0.35], [15, 0.85], [14.2, 0.85]], height: 1.2, material: metal}
  - {kind: block, polygon: [[22.2, 0.35], [23, 0.35], [23, 0.85], [22.2, 0.85]], height: 1.2, material: metal}
  - {kind: block, polygon: [[38.2, 0.35], [39, 0.35], [39, 0.85], [38.2, 0.85]], height: 1.2, material: metal}
  - {kind: block, polygon: [[46.2, 0.35], [47, 0.35], [47, 0.85], [46.2, 0.85]], height: 1.2, material: metal}
  - {kind: block, polygon: [[7.8, 31.15], [8.6, 31.15], [8.6, 31.65], [7.8, 31.65]], height: 1.2, material: metal}
  - {kind: block, polygon: [[15.8, 31.15], [16.6, 31.15], [16.6, 31.65], [15.8, 31.65]], height: 1.2, material: metal}
  - {kind: block, polygon: [[23.8, 31.15], [24.6, 31.15], [24.6, 31.65], [23.8, 31.65]], height: 1.2, material: metal}
  - {kind: block, polygon: [[43.8, 31.15], [44.6, 31.15], [44.6, 31.65], [43.8, 31.65]], height: 1.2, material: metal}
  - {kind: block, polygon: [[51.8, 31.15], [52.6, 31.15], [52.6, 31.65], [51.8, 31.65]], height: 1.2, material: metal}
