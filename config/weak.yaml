# boxpush task: WEAK agents (the paper's verification case, Sec. 4.3) in the authors'
# own environment (`box_world.model: authors`).
#
# A ROS 2 parameter file: each top-level key is a node name, and its
# `ros__parameters` are that node's declared parameters. `boxpush` reads the
# whole file; each node reads its own section.
#
# Every number says where it comes from:
#   [authors]  the authors' public code (jihao2021/box-pushing, old_code/),
#              as restated in docs/task-model.md with the file each came from
#   [paper]    stated in Ji & Jin (2024)
#   [ours]     not in either; our choice, justified in docs/task-model.md
#
# Lengths are pixels (y pointing down), angles degrees. Poses, action maps and
# learning regions are reported in metres at authors.metres_per_px.
# config/reconstruction.yaml keeps our earlier reconstruction of the task.

box_world:
  ros__parameters:
    model: authors               # [authors] the authors' world; `reconstruction` is ours (docs/task-model.md)
    authors:
      box:
        depth_px: 60.0           # [authors] extent along the heading (constant.py box_width)
        width_px: 150.0          # [authors] extent across the heading (constant.py box_height)
        start_x_px: 120.0        # [authors] fixed start (pygame_env.py reset)
        start_y_px: 240.0        # [authors]
        start_heading_deg: 0.0   # [authors] heading +x (Box.py)
      obstacle:
        centre_x_px: 270.0       # [authors] on the box's straight path
        centre_y_px: 240.0       # [authors]
        radius_px: 15.0          # [authors]
      target:
        x_px: 450.0              # [authors] the point the distance reward pulls towards
        y_px: 240.0              # [authors]
        finish_margin_px: 15.0   # [authors] success: any checkpoint beyond x_px + 15 = 465
      field_px: [600.0, 480.0]   # [authors] the picture's extent; the walls bound the box
      walls_px:                  # [authors] setup_background.py: each a row of collision points
        room_left: [20.0, 24.0, 20.0, 456.0]
        room_top: [20.0, 24.0, 300.0, 24.0]
        room_bottom: [20.0, 456.0, 300.0, 456.0]
        funnel_top: [300.0, 24.0, 450.0, 120.0]
        funnel_bottom: [300.0, 456.0, 450.0, 360.0]
        corridor_top: [450.0, 120.0, 600.0, 120.0]
        corridor_bottom: [450.0, 360.0, 600.0, 360.0]
      wall_point_spacing_px: 10.0  # [authors] every 10th pixel of the walls' chained list
      wall_points: chained       # [authors] setup_background.py's list: the walls rasterised to whole pixels, chained in wall_chain order (room_top, room_bottom, room_left, funnel_top, funnel_bottom, corridor_top, corridor_bottom), every 10th kept; `per_wall` (ours, the default before): every 10 px along each wall on its own
      push:
        translation_px: 2.5      # [paper] "each agent's pushing capability is only half": halved with the rotation; the authors' code that was read has no weak run. Its curve is the closer to Fig. 11 (docs/results.md, "Weak agents"); docs/results/weak_full_translation.yaml keeps 5 px
        unit_rotation_deg: 2.5   # [paper] 2.5 deg per push for weak agents
      collision:
        rule: checkpoints        # [authors] `exact` (ours): the box's rectangle against the disc and the wall segments
        points_per_long_face: 9  # [authors] checkpoints on each 150 px face
        points_per_short_face: 3 # [authors] checkpoints on each 60 px face
        obstacle_distance_px: 15.0  # [authors] a checkpoint nearer the obstacle centre collides
        wall_distance_px: 5.0    # [authors] a checkpoint nearer a wall point collides
      sensing_range_px: 150.0    # [authors] sector state: obstacle and wall points within 150 px
      reward:
        w_goal: 0.6              # [authors]
        w_collision: 0.1         # [authors]
        w_rotation: 0.1          # [authors]
        w_distance: 0.2          # [authors]
        goal: 900.0              # [authors] on reaching the goal
        collision: -900.0        # [authors] on a collision (ends the episode)
        rotation_offset: 0.98    # [authors] rotation term cos(team turn) - 0.98, every step
        distance_coefficient: 2.5  # [authors] env/constant.py; old_code/constant.py has 1 (docs/results/distance_1/): 2.5 is the one that gives their brute-force series 1 (docs/task-model.md)
      max_steps: 500             # [authors] step cap, not a terminal transition
      metres_per_px: 0.01        # [ours] report scale: the field is 6 x 4.8 m
    lockstep:                    # how the box_world node waits for the team over DDS (docs/lockstep.md)
      choice_timeout_ms: 1000    # [ours] wait for a step's choices; then a missing agent does not push
      startup_timeout_s: 30.0    # [ours] wait for the whole team to be discovered before the first step

agent:
  ros__parameters:
    dqn:                          # [authors] old_code/Boxer.py, run_this.py
      hidden_sizes: [16]          # [authors] one hidden layer of 16 ReLU units
      dueling: true               # [authors] value head + mean-subtracted advantage head
      learning_rate: 0.001        # [authors] Adam
      learning_rate_end: 0.001    # [authors] constant
      gamma: 0.99                 # [authors]
      loss: mse                   # [authors] mean squared TD error over the six actions
      huber_delta: 1.0            # not read with loss: mse
      epsilon_start: 1.0          # [authors]
      epsilon_end: 0.005          # [authors]
      epsilon_decay_episodes: 1   # not read: epsilon_decay_steps decays per step instead
      epsilon_decay_steps: 100000 # [authors] linear, per environment step, after the random steps
      random_steps: 2000          # [authors] warm-up steps at random
      replay_capacity: 1000       # [authors] transitions per agent
      batch_size: 32              # [authors]
      learning_starts: 2000       # [authors] learning starts after the warm-up
      train_every_steps: 5        # [authors] a learning step every 5 environment steps
      target_update_steps: 200    # [authors] learning steps per target-network copy

trainer:
  ros__parameters:
    team_size: 20                  # [paper] the large team for weak agents (Sec. 4.3)
    episodes: 8000                 # [authors] training episodes per seed
    seeds: 10                      # [ours] seeds trained by default (authors and paper: 100, --paper-scale)
    checkpoint_every_episodes: 500 # [ours] atomic checkpoint interval
    envs_per_seed: 1               # [authors] one world per seed
    success_score: 1.0             # [authors] the greedy test is one episode from the fixed start: pass or fail

analyst:
  ros__parameters:
    entropy:
      max_team_size: 20         # [ours] team sizes 1..max_team_size in the entropy table
      monte_carlo_samples: 200000  # [ours] team draws per team size for the Monte Carlo estimate
      seed: 0                   # [ours] root seed of the Monte Carlo estimate
      paper_threshold_deg: 10.0 # [paper] Fig. 9 threshold; `boxpush entropy` uses it unless
                                #         --threshold-deg is given. `predict` measures its own.
    action_map:                 # the rotation maps and the threshold rule (nodes/analyst/src/analysis.rs)
      learning_region:          # [ours] the effective learning region (paper Fig. 4): where the box
                                #         passes the obstacle, from 90 px before its centre to 30 px
                                #         after, the room's full height; metres (1 px = 0.01 m)
        obstacle_approach:
          rectangle_m: [1.8, 3.0, 0.24, 4.56]   # [ours] [x_min, x_max, y_min, y_max]
      min_count_per_run: 0.25   # [ours] a magnitude with fewer applied rotations inside the region than
                                #         this x the runs counted is beyond the threshold (paper Sec. 4.2:
                                #         "a set limit"); per run, so 10 seeds and 100 are judged alike
      successful_episodes_only: true  # [paper] maps "combine all successful box-pushing runs" (Sec. 4.2)
      distinct_runs_only: true  # [ours] a greedy team repeats one trajectory exactly: repeats of a run
                                #         within one trained seed count once
