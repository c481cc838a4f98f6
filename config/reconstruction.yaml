# boxpush task: our RECONSTRUCTION of the strong-agent task from the paper's text (Sec. 4.2).
#
# The default task is config/strong.yaml, the authors' own environment; this
# file keeps the reconstruction that earlier results in docs/results/ came from,
# so the two task models can be compared (docs/task-model.md).
#
# A ROS 2 parameter file: each top-level key is a node name, and its
# `ros__parameters` are that node's declared parameters. `boxpush` reads the
# whole file; each node reads its own section.
#
# Every number says where it comes from:
#   [paper]  stated in Ji & Jin (2024)
#   [recon]  not in the paper; a reconstruction, justified in docs/task-model.md
#
# Lengths are metres, angles degrees.

box_world:
  ros__parameters:
    field:
      width_m: 24.0          # [recon] corridor length along x
      height_m: 10.0         # [recon] distance between the side walls
    obstacle:
      centre_x_m: 12.0       # [recon] disc in the middle of the corridor
      centre_y_m: 5.0        # [recon]
      radius_m: 2.0          # [recon] leaves two 3 m gaps, narrower than the box's 4 m long side
    box:
      width_m: 1.0           # [recon] short side (box x axis; regions R1-R4 push on the long faces)
      length_m: 4.0          # [recon] long side (box y axis), starts across the corridor
      start_x_m: 4.0         # [recon]
      start_y_m: 5.0         # [recon]
      start_heading_deg: 0.0 # [recon] long side across the corridor: it must rotate to pass a gap
    goal:
      x_m: 21.0              # [recon] the '+' the distance reward pulls towards
      y_m: 5.0               # [recon]
      finish_x_m: 21.0       # [recon] success when the box centre crosses this line
    push:
      unit_rotation_deg: 5.0 # [paper] 5 deg per push for strong agents
      translation_m: 0.25    # [recon] box travel per unit push
      ring_moves_per_step: 3 # [recon] 3 = any region reachable in one step
    sensing:
      range_m: 1.0           # [recon] reach of the 8 sensing segments beyond the box faces
    episode:
      max_steps: 150         # [recon] step limit of an episode
    reward:
      w_distance: 1.0        # [recon] w1, per metre of progress towards the goal
      w_rotation: 1.0        # [recon] w2, per unit of alignment of the long side with the corridor
      w_collision: 1.0       # [recon] w3, per rejected (colliding) move
      w_goal: 10.0           # [recon] w4, on reaching the finish line
    lockstep:                # how the box_world node waits for the team over DDS (docs/lockstep.md)
      choice_timeout_ms: 1000  # [recon] wait for a step's choices; then a missing agent counts as not pushing
      startup_timeout_s: 30.0  # [recon] wait for the whole team to be discovered before the first step

agent:
  ros__parameters:
    dqn:                          # all [recon]: the paper gives no DQN details; calibrated in docs/calibration.md
      hidden_sizes: [64, 64]      # MLP 9 -> 64 -> 64 -> 6
      dueling: true               # value + advantage heads (the earlier papers' architecture, per a secondary source)
      learning_rate: 0.001        # Adam, while epsilon decays
      learning_rate_end: 0.0      # Adam at the last episode, linear after the decay: freezes the greedy policy
      gamma: 0.95                 # discount per step
      loss: huber                 # TD loss: huber, or mse (the authors': squared error over all six actions)
      huber_delta: 1.0            # Huber loss transition, Q units
      epsilon_start: 1.0          # exploration at episode 0
      epsilon_end: 0.01           # exploration after the decay (0.05 left greedy teams stuck, see calibration)
      epsilon_decay_episodes: 300 # linear decay length, episodes
      epsilon_decay_steps: 0      # > 0: decay per environment step over this many instead (authors: 100000)
      random_steps: 0             # first environment steps at random (authors: 2000)
      replay_capacity: 50000      # transitions per agent
      batch_size: 32              # transitions per gradient step
      learning_starts: 500        # transitions collected before the first gradient step
      train_every_steps: 1        # env steps per gradient step
      target_update_steps: 250    # gradient steps per target-network copy

trainer:
  ros__parameters:
    team_size: 10                  # [paper] the large team trained once (Sec. 4.2)
    episodes: 500                  # [recon] training episodes per seed (paper: 40,000)
    seeds: 10                      # [recon] seeds trained by default (paper: 100)
    checkpoint_every_episodes: 50  # [recon] atomic checkpoint interval
    envs_per_seed: 8               # [recon] box worlds run side by side per seed (one forward for all)
    success_score: 0.8             # [recon] greedy score at which a seed counts as trained (docs/calibration.md)

analyst:
  ros__parameters:
    entropy:
      max_team_size: 20         # [recon] team sizes 1..max_team_size in the entropy table
      monte_carlo_samples: 200000  # [recon] team draws per team size for the Monte Carlo estimate
      seed: 0                   # [recon] root seed of the Monte Carlo estimate
      paper_threshold_deg: 15.0 # [paper] Fig. 5 threshold; `boxpush entropy` uses it unless
                                #         --threshold-deg is given. `predict` measures its own.
    action_map:                 # the rotation maps and the threshold rule (nodes/analyst/src/analysis.rs)
      learning_region:          # [recon] the effective learning region (paper Fig. 4): the approach to the
                                #         two gaps, from 2 m before the disc's front to its centre line,
                                #         where the box must have turned to fit a gap; world frame, metres
        lower_gap_approach:
          rectangle_m: [8.0, 12.0, 0.0, 5.0]   # [recon] [x_min, x_max, y_min, y_max]
        upper_gap_approach:
          rectangle_m: [8.0, 12.0, 5.0, 10.0]  # [recon]
                                # a shape may instead be a polygon: `polygon_m: [x0, y0, x1, y1, x2, y2, ...]`
      min_count_per_run: 0.25   # [recon] a magnitude with fewer applied rotations inside the region than
                                #         this x the runs counted is beyond the threshold (paper Sec. 4.2:
                                #         "a set limit"); per run, so 10 seeds and 100 are judged alike.
                                #         0.25 = seen in the region at least once per four runs
      successful_episodes_only: true  # [paper] maps "combine all successful box-pushing runs" (Sec. 4.2)
      distinct_runs_only: true  # [recon] a greedy team repeats one trajectory exactly: repeats of a run
                                #         within one trained seed count once (docs/calibration.md)
