# Parameters of the rimless_ros nodes (ros2 run ... --ros-args --params-file config/rimless.yaml,
# or launch/rimless.launch.py).  Units and ranges: docs/ros.md.
simulator:
  ros__parameters:
    alpha: 0.5235987755982988     # [rad] angle between adjacent legs, (0, pi/2); pi/6
    phi: 0.1                      # [rad] slope, |phi| < pi/2 - alpha/2
    mass: 1.0                     # [kg] > 0
    leg_length: 1.0               # [m] > 0
    gravity: 9.81                 # [m/s^2] > 0
    model: nonlinear              # nonlinear (eq. 4.01) | linear (eq. 4.015)
    # theta_dot0 [rad/s] >= 0: leave it out to get model.default_theta_dot0 of the
    # parameters above (computed at start-up).
    publish_rate: 100.0           # [Hz of sim time] (0, 10000]
    real_time_factor: 1.0         # 1 = real time, 0 = as fast as possible
    burst_limit: 10               # most /joint_states samples per timer tick
    max_steps: 0                  # stop after this many impacts, 0 = unlimited
    start_paused: false
    frame_id: ''
analyzer:
  ros__parameters:
    use_sim_time: true            # the analyzer runs on the simulator's /clock
    rerun: 'off'                  # off | file (rerun_path) | grpc (rerun_url)
    rerun_path: rimless_analysis.rrd
    rerun_url: rerun+http://127.0.0.1:9876/proxy
    noise_floor: 1.0e-9           # [-] estimates only where |error| > noise_floor * theta_dot_eq
    abs_noise_floor: 1.0e-12      # [rad/s] ... and > abs_noise_floor
    energy_publish_rate: 100.0    # [Hz wall] energy topics (latest sample); 0 = every sample
