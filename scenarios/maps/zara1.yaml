# Static obstacles of the scene in the trajectory frame [m]: written by experiments/scene_maps.py (do not edit by hand; rerun it).
scene: zara1
recordings:
- crowds_zara01
extent:
- -1.2
- -1.4
- 16.5
- 13.4
sources:
- scene_maps/UCY/zara01/annotated.svg
- scene_maps/UCY/students03/H.txt
transform: 'world [m] -> annotated.svg / reference.png pixels (x right, y down): the inverse of students03/H.txt
  (centred pixels, y up or down: the better fit), rotated and shifted by the fit (mean depth of the recorded
  positions in the annotated obstacles)'
fit:
  shift_px:
  - -2.35
  - 2.94
  rotation_rad: 0.0344
  pixel_y_up: true
  cost_px_other_y: 0.622
  cost_px_unrefined: 0.284
  cost_px_fitted: 0.217
unused: 'map.xml and static.txt: another annotator''s frame (map.xml spans x -7..6 m)'
world_to_frame:
- - 47.485676807
  - -1.441836338
  - 7.771549015
- - -1.634990181
  - -41.875832116
  - 591.152657506
- - 0.0
  - 0.0
  - 1.0
correction:
  carve_margin_m: 0.15
  what: obstacle cells within the margin of a recorded position or step cleared (people walked there),
    then the boundaries retraced
  area_cleared_m2: 3.88
  obstacle_area_m2_before: 81.4
violations_before:
  positions_inside: 68
  steps_crossing: 43
  positions: 5153
  steps: 5005
violations_after:
  positions_inside: 0
  steps_crossing: 0
  positions: 5153
  steps: 5005
resolution_m: 0.05
simplify_tolerance_m: 0.03
polygons:  # closed rings of (x, y) [m]; inside = inside an odd number of rings
  - [[6.050, 0.125], [6.600, 0.125], [6.600, 0.225], [6.550, 0.275], [6.550, 0.975], [6.500, 1.025], [6.450, 1.275], [5.525, 2.300], [5.425, 2.300], [5.275, 2.400], [3.075, 2.350], [3.025, 2.300], [1.475, 2.300], [1.400, 2.225], [1.300, 1.875], [1.200, 1.725], [1.200, 1.275], [1.150, 1.225], [1.150, 0.875], [1.100, 0.825], [1.125, 0.300], [2.175, 0.300], [2.225, 0.250], [3.475, 0.250], [3.525, 0.200], [4.775, 0.200], [4.825, 0.150]]
  - [[-0.150, 0.375], [-0.100, 0.375], [-0.125, 1.250]]
  - [[-0.100, 1.575], [-0.050, 1.575], [-0.075, 2.250]]
  - [[6.500, 1.875], [6.550, 1.875], [6.550, 2.025], [6.500, 2.075], [6.500, 2.475], [6.375, 2.500], [6.300, 2.425], [6.450, 2.125]]
  - [[6.000, 2.225], [6.050, 2.225], [6.000, 2.425], [5.825, 2.450], [5.800, 2.425]]
  - [[-0.100, 2.375], [-0.050, 2.375], [-0.075, 2.900]]
  - [[10.750, 6.425], [11.625, 6.400], [11.850, 6.525], [12.000, 6.675], [12.000, 6.775], [12.050, 6.825], [12.050, 8.275], [12.000, 8.325], [12.000, 8.875], [11.950, 8.925], [11.950, 9.475], [11.900, 9.525], [11.850, 10.725], [11.900, 10.775], [11.900, 12.225], [11.950, 12.275], [11.950, 12.475], [12.025, 12.550], [12.150, 12.575], [12.125, 13.400], [0.250, 13.375], [0.250, 12.825], [0.200, 12.775], [0.200, 11.175], [0.150, 11.125], [0.150, 9.775], [0.250, 9.675], [0.250, 9.525], [0.350, 9.325], [0.350, 9.225], [0.525, 9.200], [0.600, 9.125], [0.600, 8.975], [0.650, 8.925], [0.700, 8.675], [0.950, 8.375], [0.950, 8.275], [1.025, 8.150], [3.025, 8.100], [3.075, 8.050], [4.325, 8.050], [4.375, 8.000], [5.575, 8.000], [5.625, 7.950], [7.475, 7.950], [7.525, 7.900], [8.775, 7.900], [8.825, 7.850], [9.425, 7.850], [9.450, 7.625], [9.500, 7.575], [9.500, 7.425], [9.450, 7.375], [9.500, 7.325], [9.500, 6.925], [10.125, 6.700], [10.200, 6.625], [10.225, 6.450]]
