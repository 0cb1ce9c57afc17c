# Gains tuned by unicycle-tune for Case 3 (iae, 300 trials, training seeds 0:10).
# Held-out IAE (seeds 10000..10019, nominal robot): tuned 191.1589 m s, published 251.9158 m s.
# Use with: unicycle-sim --case 3 --params pure_pursuit.yaml
reference_trajectory:
  ros__parameters:
    period: 0.1
    duration: 200.0
    lockstep: false
    trajectory: figure_eight
    radius: 1.0
    omega: 0.25
    start_time: 0.0
    offset: [0.0, 0.0]
    radius_step: -0.1
    radius_step_period: 60.0
    line_start: [1.0, 0.0]
    line_velocity: [0.0, 0.25]
    point: [1.0, -2.0]
    excitation_size: [4.0, 2.0]
    excitation_speed: [0.1, 0.7]
    excitation_sweep_period: 27.5
    frame_id: odom
    waypoints: ''
    corner_tolerance: 0.2
    limit_margin: 0.8
    u_max: 0.75
    w_max: 1.745
    du_max: 0.3
    dw_max: 1.745
    a: 0.2
    wait_for_subscribers: 0
    run_nodes: ''
    time_origin: 0.0
kinematic_controller:
  ros__parameters:
    period: 0.1
    lockstep: false
    a: 0.2
    saturation: sinatan
    kx: 0.1
    ky: 0.1
    lx: 0.1
    ly: 0.1
    law: pure_pursuit
    kanayama_kx: 1.0
    kanayama_ky: 4.0
    kanayama_ktheta: 4.0
    pp_lookahead_time: 1.7816243496347746
    pp_min_lookahead: 0.8566434651498904
    pp_max_lookahead: 1.278551842068078
    pp_min_radius: 0.10658353652541627
    pp_min_speed: 0.11847114279125948
    pp_approach_distance: 0.6
    pp_min_approach_speed: 0.05
    pp_goal_tolerance: 0.25
    pp_search_distance: 1.0
    enable_stamped_cmd_vel: true
    base_frame_id: ''
    trigger: odom
    autostart: true
    odom_timeout: 0.5
    reference_timeout: 0.5
    u_max: 0.75
    w_max: 1.745
    du_max: 0.3
    dw_max: 1.745
    odom_qos_reliability: best_effort
    odom_qos_depth: 10
    cmd_vel_qos_reliability: reliable
    cmd_vel_qos_depth: 10
    report_period: 10.0
    thread_priority: 0
    wait_for_subscribers: 0
    run_nodes: ''
dynamic_compensator:
  ros__parameters:
    period: 0.1
    lockstep: false
    saturation: sinatan
    ku: 7.0481004700398735
    kw: 2.836215589688028
    lu: 8.3367550140241
    lw: 3.594970412718993
    theta_hat0: [0.1736, 0.16726666666666667, -0.00033266666666666666, 0.6643333333333333, 0.0017533333333333333, 0.7178666666666667]
    theta_source: paper
    theta_min: [-1.0e+100, -1.0e+100, -1.0e+100, -1.0e+100, -1.0e+100, -1.0e+100]
    theta_max: [1.0e+100, 1.0e+100, 1.0e+100, 1.0e+100, 1.0e+100, 1.0e+100]
    compensate: true
    adapt: true
    adapt_start: 100.0
    measurement_delay: 0.0
    gamma: [0.6284467504645754, 3.5265740984610834, 0.149810418999486, 0.11505864014695126, 0.003591662279676193, 0.3609535729745187]
    gamma_sigma: [0.0005, 0.001, 0.001, 6.0e-05, 0.001, 0.001]
    enable_stamped_cmd_vel: true
    base_frame_id: ''
    odom_timeout: 0.5
    desired_timeout: 0.5
    time_origin: 0.0
    u_max: 0.75
    w_max: 1.745
    du_max: 0.3
    dw_max: 1.745
    odom_qos_reliability: best_effort
    odom_qos_depth: 10
    cmd_vel_qos_reliability: reliable
    cmd_vel_qos_depth: 10
    cmd_vel_desired_qos_reliability: reliable
    report_period: 10.0
    thread_priority: 0
    wait_for_subscribers: 0
    wait_for_theta_subscribers: 0
    run_nodes: ''
robot_sim:
  ros__parameters:
    period: 0.1
    duration: 200.0
    lockstep: false
    model: dynamic
    physics_preset: light
    physics_file: ''
    theta: [0.2604, 0.2509, -0.000499, 0.9965, 0.00263, 1.0768]
    a: 0.2
    u_max: 0.75
    w_max: 1.745
    du_max: 0.3
    dw_max: 1.745
    x0: 0.2
    y0: 0.0
    psi0: 0.0
    substeps: 1
    noise: false
    noise_seed: 0
    noise_std_xy: 0.01
    noise_std_uw: 0.01414213562373095
    odom_frame_id: odom
    base_frame_id: base_link
    enable_stamped_cmd_vel: true
    wait_for_subscribers: 0
    wait_for_clock_subscribers: 0
    wait_for_truth_subscribers: 0
    run_nodes: ''
    resend_period: 0.5
view_publisher:
  ros__parameters:
    lockstep: false
    view_period: 0.1
    a: 0.2
    frame_id: odom
    base_frame_id: base_link
    footprint_length: 0.455
    footprint_width: 0.381
    footprint_offset: 0.0
    path_period: 1.0
    trail_length: 200
    trail_spacing: 0.05
    ahead_length: 50
    u_max: 0.75
    w_max: 1.745
    publish_tf: true
    wait_for_subscribers: 0
    run_nodes: ''
foxglove_server:
  ros__parameters:
    host: '127.0.0.1'
    port: 8765
    topics: 'view/markers:visualization_msgs/msg/MarkerArray view/reference_ahead:nav_msgs/msg/Path view/trail_truth:nav_msgs/msg/Path view/trail_odom:nav_msgs/msg/Path view/error:geometry_msgs/msg/Vector3Stamped view/limits:geometry_msgs/msg/TwistStamped reference_path:nav_msgs/msg/Path odom:nav_msgs/msg/Odometry ground_truth:nav_msgs/msg/Odometry cmd_vel_desired:geometry_msgs/msg/TwistStamped cmd_vel:geometry_msgs/msg/TwistStamped theta_hat:std_msgs/msg/Float64MultiArray'
    wait_for_client: false
bag_recorder:
  ros__parameters:
    bag: ''
    topics: 'reference:trajectory_msgs/msg/MultiDOFJointTrajectory reference_path odom:nav_msgs/msg/Odometry ground_truth:nav_msgs/msg/Odometry cmd_vel_desired:geometry_msgs/msg/TwistStamped cmd_vel:geometry_msgs/msg/TwistStamped theta_hat:std_msgs/msg/Float64MultiArray /clock:rosgraph_msgs/msg/Clock'
    depth: 1000
    discovery_period: 0.2
    log_time: receive
bag_player:
  ros__parameters:
    bag: ''
    rate: 1.0
    topics: ''
    clock: true
    depth: 1000
    wait_for_subscribers: 0
    wait_timeout: 30.0
