# Static obstacles of the scene in the trajectory frame [m]: written by experiments/scene_maps.py (do not edit by hand; rerun it).
scene: hotel
recordings:
- biwi_hotel
extent:
- -4.3
- -11.4
- 5.4
- 5.4
sources:
- scene_maps/ETH/seq_hotel/map.png
- scene_maps/ETH/seq_hotel/H.txt
transform: 'world [m] -> map.png / reference.png pixels (x right, y down): the inverse of H.txt (which
  takes image (row, column) to world), row and column swapped'
world_to_frame:
- - 2.028197217
  - 49.150199762
  - 500.998869168
- - 49.288748236
  - -3.154424242
  - 271.000404427
- - -0.010213194
  - -0.000582748
  - 1.0
correction:
  carve_margin_m: 0.15
  what: obstacle cells within the margin of a recorded position or step cleared (people walked there),
    then the boundaries retraced
  area_cleared_m2: 0.11
  obstacle_area_m2_before: 2.09
violations_before:
  positions_inside: 9
  steps_crossing: 1
  positions: 6543
  steps: 6154
violations_after:
  positions_inside: 0
  steps_crossing: 0
  positions: 6543
  steps: 6154
resolution_m: 0.05
simplify_tolerance_m: 0.03
polygons:  # closed rings of (x, y) [m]; inside = inside an odd number of rings
  - [[-0.650, -10.125], [-0.600, -10.125], [-0.600, -10.025], [-0.550, -9.975], [-0.600, -9.875], [-0.600, -9.675], [-0.550, -9.625], [-0.600, -9.575], [-0.600, -9.025], [-0.550, -8.975], [-0.550, -8.775], [-0.600, -8.725], [-0.600, -7.875], [-0.725, -7.700], [-0.975, -7.600], [-1.025, -7.650], [-1.175, -7.650], [-1.400, -7.825], [-1.350, -8.025], [-1.100, -8.175], [-1.150, -8.425], [-1.225, -8.500], [-1.325, -8.500], [-1.400, -8.625], [-1.400, -10.025], [-1.325, -10.100], [-0.975, -10.100], [-0.875, -10.050], [-0.825, -10.100]]
  - [[-1.050, -5.225], [-0.875, -5.250], [-0.850, -5.075], [-1.025, -5.000], [-1.100, -5.175]]
  - [[-0.900, -1.875], [-0.825, -1.900], [-0.750, -1.825], [-0.750, -1.675], [-0.925, -1.600], [-1.000, -1.675], [-1.000, -1.825]]
  - [[-0.850, 1.775], [-0.825, 1.750], [-0.750, 1.825], [-0.750, 1.925], [-0.925, 2.050], [-1.000, 1.975], [-1.000, 1.825]]
