# Example parameters of the lwplan-ros2 planner node:
#   lwplan-ros2 --ros-args --params-file params.yaml
# Every key is optional; the values shown are the defaults unless a comment says otherwise.
lwplan_planner:
  ros__parameters:
    map_topic: /map              # nav_msgs/OccupancyGrid (start-up only)
    map_transient_local: true    # map QoS durability as map_server's; false = volatile (start-up only)
    service_name: make_plan      # nav_msgs/srv/GetPlan (start-up only)
    path_topic: plan             # every found nav_msgs/Path (start-up only)
    guidance_topic: guidance_map # guidance maps as OccupancyGrid 0..100 (start-up only)
    publish_guidance: true       # default false
    frame_id: map                # default "": the map's own header.frame_id
    planner: RRTstar             # RRT, RRTstar, InformedRRTstar, PRM, BITstar, ABITstar, AITstar, EITstar
    guided: true                 # false: uniform sampling
    bias_factor: 0.9             # probability of a guided draw, 0..1
    time_limit: 0.5              # seconds per request (default 1.0)
    range: 0.0                   # tree step, metres; 0 = OMPL's (a fifth of the map's diagonal)
    robot_radius: 0.15           # metres obstacles are grown by (default 0)
    occupied_threshold: 65       # cell values >= this are obstacles (1..100)
    unknown_is_free: false       # unknown (-1) cells are obstacles unless true
    space: realvector            # realvector, se2 or dubins
    turning_radius: 0.5          # metres, dubins only (default 1.0)
    model: ""                    # .onnx or .pt guidance network; "" = the shipped model
    backend: auto                # auto, onnx or torch
    device: cpu                  # cpu, cuda or cuda:N
    seed: 0                      # random seed of every plan
    max_cells: 16777216          # larger maps are refused
    max_concurrent_plans: 2      # more requests at once are refused (start-up only)
    interpolate: true            # poses at most one cell apart
