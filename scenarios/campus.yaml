# relaymap campus (issue 21): a 56 x 44 m site, four office wings on 2 to 3 m halls, built by build_campus.py.
name: campus
map: campus_map.yaml         # map_server yaml, path relative to this file
unknown_is_solid: true
source: [28.0, 22.0]         # where the concourse crosses the hall between the wings: relay chains reach every wing
robots:
  count: 30
  placement: near_source
  spacing_m: 0.6
radio: {range_m: 4.0, occlusion: false, drop_prob: 0.0}
robot: {radius: 0.2, max_v: 0.26, max_w: 1.82}
lidar: {beams: 360, range_min: 0.12, range_max: 3.5, rate_hz: 5.0, sigma: 0.01}
odometry: {alpha_trans: 0.10, alpha_rot: 0.10, drift_rad_per_m: 0.015, slip_prob_per_m: 0.03, slip_max_m: 0.3, slip_max_deg: 10.0}  # worn TurtleBot3, docs/slam.md
limits: {max_iterations: 200, max_sim_time_s: 7200}
frontiers: {min_size_cells: 8}
slam: {teammate_fixes: true}  # fixes from teammates seen in the scan along corridors, docs/slam.md
