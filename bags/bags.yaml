# Written by `python -m apc_bridge ship --out bags`; the tests hold each bag to it.
car_racing:
  episodes: 10
  mean_return: 252.978
  messages:
    /apc/step: 10010
    /cmd_vel: 10000
    /odom: 10010
    /track: 1
  options:
    track_seed: 0
  size_bytes: 1450763
  steps: 10000
  success_rate: 0.0
  task: car_racing
franka_kitchen_light_switch:
  episodes: 100
  mean_return: 12.002
  messages:
    /apc/step: 11963
    /joint_command: 11863
    /joint_states: 11963
    /kettle/odom: 11963
    /object_states: 11963
  options:
    task: light switch
  size_bytes: 7719405
  steps: 11863
  success_rate: 0.93
  task: franka_kitchen
franka_kitchen_slide_cabinet:
  episodes: 100
  mean_return: 60.422
  messages:
    /apc/step: 7719
    /joint_command: 7619
    /joint_states: 7719
    /kettle/odom: 7719
    /object_states: 7719
  options:
    task: slide cabinet
  size_bytes: 4987324
  steps: 7619
  success_rate: 1.0
  task: franka_kitchen
pointmaze_bottom_left:
  episodes: 100
  mean_return: -154.22
  messages:
    /apc/step: 17398
    /cmd_vel: 17298
    /odom: 17398
  options:
    goal: bottom_left
  size_bytes: 2258404
  steps: 17298
  success_rate: 0.89
  task: pointmaze
pointmaze_bottom_right:
  episodes: 100
  mean_return: -153.897
  messages:
    /apc/step: 17342
    /cmd_vel: 17242
    /odom: 17342
  options:
    goal: bottom_right
  size_bytes: 2247343
  steps: 17242
  success_rate: 0.89
  task: pointmaze
pointmaze_top_left:
  episodes: 100
  mean_return: -152.66
  messages:
    /apc/step: 17234
    /cmd_vel: 17134
    /odom: 17234
  options:
    goal: top_left
  size_bytes: 2239583
  steps: 17134
  success_rate: 0.92
  task: pointmaze
pointmaze_top_right:
  episodes: 100
  mean_return: -154.205
  messages:
    /apc/step: 17319
    /cmd_vel: 17219
    /odom: 17319
  options:
    goal: top_right
  size_bytes: 2250913
  steps: 17219
  success_rate: 0.85
  task: pointmaze
