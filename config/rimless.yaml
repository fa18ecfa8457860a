# Parameters of the rimless_ros nodes (ros2 run ... --ros-args --params-file config/rimless.yaml,
# or launch/rimless.launch.py).  Units and ranges: docs/ros.md.
# Generated from the ParamSpec tables (rimless_ros/ros/parameters.py)
# by `make params`: edit the specs, not this file.
simulator:
  ros__parameters:
    alpha: 0.5235987755982988         # [rad] (0, pi/2); together with phi: |phi| < pi/2 - alpha/2
    phi: 0.1                          # [rad] (-pi/2, pi/2); |phi| < pi/2 - alpha/2 (impact posture above the ground; depends on alpha)
    mass: 1.0                         # [kg] [1e-100, 1e100]; so that omega = sqrt(g/l) and m g l stay finite in float64
    leg_length: 1.0                   # [m] [1e-100, 1e100]; so that omega = sqrt(g/l) and m g l stay finite in float64
    gravity: 9.81                     # [m/s^2] [1e-100, 1e100]; so that omega = sqrt(g/l) and m g l stay finite in float64
    model: 'nonlinear'                # nonlinear | linear
    # theta_dot0: [rad/s] [0, inf); left out = `model.default_theta_dot0` of the start-up values of alpha, phi, mass, leg_length, gravity, model
    publish_rate: 100.0               # [Hz of sim time] (0, 10000]
    real_time_factor: 1.0             # [0, 1e+06]
    burst_limit: 10                   # [messages] [1, 100000]
    max_steps: 0                      # [impacts] [0, 2**62]
    start_paused: false               # true | false; read-only
    frame_id: ''                      # any string; at most 256 characters
    terrain_sigma: 0.0                # [rad] [0, pi/2]; at most pi/2, the largest admissible |phi_i|
    terrain_seed: 0                   # [0, 2**62]
analyzer:
  ros__parameters:
    use_sim_time: true                # the analyzer runs on the simulator's /clock
    rerun: 'off'                      # off | file | grpc (file: rerun_path, grpc: rerun_url); read-only
    rerun_path: 'rimless_analysis.rrd' # non-empty path; at most 4096 characters; read-only
    rerun_url: 'rerun+http://127.0.0.1:9876/proxy' # rerun+http://127.0.0.1:PORT/proxy; at most 4096 characters; read-only
    noise_floor: 1.0e-09              # [0, 0.001]
    abs_noise_floor: 1.0e-12          # [rad/s] [1e-300, 1]
    energy_publish_rate: 100.0        # [Hz of wall time] [0, 1000]
