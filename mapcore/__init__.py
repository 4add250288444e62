"""Pure map algorithms shared by the world, the robots and central.

Occupancy grids and their coordinates (``grid``), 2-D pose algebra (``poses``), where a robot of a given
radius fits (``traversability``), geodesic distances (``geodesic``), frontier extraction (``frontiers``,
thesis Algorithm 5), rigid registration of point sets (``registration``) and map files (``mapio``).
Nothing here does I/O on the wire or imports a process package (agents, central, world, protocol).
"""
