# Static obstacles of the scene in the trajectory frame [m]: written by experiments/scene_maps.py (do not edit by hand; rerun it).
scene: zara2
recordings:
- crowds_zara02
extent:
- -1.4
- -1.3
- 16.6
- 15.0
hand_edits:
  svg_paths_made_walkable:
  - path3759
  - path3767
  reason: the parked car at the bottom left of the Zara annotation is in the zara01 frame only; the zara02
    camera frame shows open pavement there
sources:
- scene_maps/UCY/zara02/annotated.svg
- scene_maps/UCY/students03/H.txt
transform: 'world [m] -> annotated.svg / reference.png pixels (x right, y down): the inverse of students03/H.txt
  (centred pixels, y up or down: the better fit), rotated and shifted by the fit (mean depth of the recorded
  positions in the annotated obstacles)'
fit:
  shift_px:
  - -0.97
  - 75.52
  rotation_rad: 0.0283
  pixel_y_up: true
  cost_px_other_y: 0.546
  cost_px_unrefined: 2.981
  cost_px_fitted: 0.263
unused: 'map.xml and static.txt: another annotator''s frame (map.xml spans x -7..6 m)'
world_to_frame:
- - 47.494769283
  - -1.186288622
  - 7.322845491
- - -1.345208328
  - -41.883850429
  - 661.597260455
- - 0.0
  - 0.0
  - 1.0
correction:
  carve_margin_m: 0.15
  what: obstacle cells within the margin of a recorded position or step cleared (people walked there),
    then the boundaries retraced
  area_cleared_m2: 1.82
  obstacle_area_m2_before: 67.5
violations_before:
  positions_inside: 42
  steps_crossing: 110
  positions: 9722
  steps: 9518
violations_after:
  positions_inside: 0
  steps_crossing: 0
  positions: 9722
  steps: 9518
resolution_m: 0.05
simplify_tolerance_m: 0.03
polygons:  # closed rings of (x, y) [m]; inside = inside an odd number of rings
  - [[-0.100, 2.075], [-0.050, 2.075], [-0.075, 3.150]]
  - [[10.700, 8.075], [11.925, 8.050], [12.050, 8.175], [12.050, 9.925], [12.100, 9.975], [12.100, 10.175], [12.050, 10.225], [12.050, 10.775], [12.100, 10.825], [12.100, 13.625], [12.150, 13.675], [12.125, 15.000], [0.200, 14.975], [0.200, 13.225], [0.150, 13.175], [0.150, 11.225], [0.100, 11.175], [0.100, 10.475], [0.175, 10.450], [0.225, 10.500], [0.350, 10.425], [0.575, 9.850], [3.075, 9.800], [3.125, 9.750], [4.625, 9.750], [4.675, 9.700], [6.175, 9.700], [6.225, 9.650], [6.925, 9.700], [6.975, 9.650], [8.475, 9.650], [8.525, 9.600], [9.425, 9.600], [9.525, 9.050], [9.550, 9.375], [9.600, 9.425], [9.600, 11.575], [9.550, 11.625], [9.550, 12.325], [9.625, 12.450], [9.775, 12.450], [9.850, 12.375], [9.850, 11.625], [9.900, 11.575], [9.900, 9.425], [9.850, 9.375], [9.850, 8.975], [9.550, 8.675], [10.175, 8.450], [10.200, 8.225], [10.275, 8.100]]
