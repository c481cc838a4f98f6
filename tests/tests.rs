//! The one integration-test binary of the `boxpush` program. Each module
//! drives the real `boxpush` executable as a user would.
//!
//! - `analyze_cli`: `boxpush analyze` numbers against an independent count,
//!   for bags from boxpush_recorder and Python rosbags (MCAP, sqlite3); a
//!   changed world or learning region changes the counts; bad bags refused.
//! - `authors_cli`: the authors' world (the default task) end to end: a tiny
//!   sweep scored by one greedy episode per seed, and a seed's bits.
//! - `bag_cli`: `boxpush bag info` and `boxpush bag recover` output, and
//!   refusals of files that are not bags.
//! - `config_errors`: bad task configs are refused with file, key and reason,
//!   and nothing is written.
//! - `entropy_cli`: `boxpush entropy` tables, files and argument errors.
//! - `faults`: the fault suite (docs/faults.md): teams of 10 under random SIGKILLs, a
//!   stall and a late start, greedy and training; the world, the analyst and the recorder
//!   killed under launch; 10,000 hostile and garbage choices from Cyclone DDS; isolation
//!   between ROS domains. ROS domains 90 to 97.
//! - `faults_files`: a generated corpus of 200+ corrupt and truncated bags, weights and
//!   configs, each refused with a clear error naming the file, no panic and no output.
//! - `field_cli`: the field drawing.
//! - `foxglove_layout`: the shipped Foxglove layout reads only our topics and fields.
//! - `jazzy_interop`: real ROS 2 Jazzy (rclpy 7.1.6 on Fast DDS, msgs/ built by the Jazzy
//!   toolchain) beside `boxpush launch`, `record` and `analyst`: graph, parameters
//!   (read_only where a set is refused), rosout names, an rclpy agent in the team, a
//!   depth-10 subscriber that gets every state, the world's markers following the states,
//!   the analyst's images, the reset service and the world's parameters, what rclpy
//!   publishes recorded and counted. ROS domains 140 to 159.
//! - `launch_cli`: the ROS 2 node set as processes (`boxpush launch`, `agent`,
//!   `param`): bit-identical to the evaluator, Ctrl-C, a crashed agent, hostile
//!   choices from Cyclone DDS, an agent started by hand, the live analyst against
//!   `boxpush analyze` of the recorded bag, an agent's decisions, absent, dead,
//!   stalled and restarted agents, train mode, the reset service, and no libtorch in
//!   any node process. Uses ROS domains 66 and 79 to 89.
//! - `launch_scripts`: `boxpush.launch.py` compiled, described without ROS and its
//!   commands run as a team. ROS domain 74.
//! - `netns`: the world and the agents in two network namespaces joined by a
//!   veth pair (two hosts), a greedy episode over DDS equal to the evaluator's;
//!   and no discovery with multicast off on the link. Needs root. ROS domains 71, 72.
//! - `node_procs`: helpers for the node-process tests (a child-process guard,
//!   greedy weights, step logs).
//! - `predict_cli`: `boxpush predict` end to end on a tiny task, and its refusal
//!   when no seed trained well enough. ROS domain 78.
//! - `record_cli`: `boxpush record` recording what Eclipse Cyclone DDS (from
//!   Python) publishes; SIGINT, SIGTERM, SIGKILL and recovery, the bag read
//!   back with our reader and Python rosbags. Uses ROS domains 61 to 65.
//! - `render`: `boxpush render`: one GIF frame per step, frame 0's box at the
//!   start pose by pixel, a bag's regions, the run's config found beside the
//!   input, bad input refused naming the file.
//! - `ros_interop`: a Python Eclipse Cyclone DDS peer decodes `/box_world/state`
//!   and finds every node of a launched team in `ros_discovery_info`, as
//!   `ros2 node list` would. ROS domain 70.
//! - `sweep_cli`: `boxpush sweep` and `sweep merge` on a tiny task: shards merged
//!   equal the whole sweep, reruns train only missing cells, the prediction's
//!   source is stated, bad --teams/--seeds/--shard refused.
//! - `train_cli`: `boxpush train` files, reproducibility, kill and resume,
//!   refusals.
//! - `eval_cli`: `boxpush eval` and `boxpush baseline`, the agent files as
//!   Python reads them, refusals of bad weight files.

mod util;

mod analyze_cli;
mod authors_cli;
mod bag_cli;
mod config_errors;
mod entropy_cli;
mod eval_cli;
mod faults;
mod faults_files;
mod field_cli;
mod foxglove_layout;
mod jazzy_interop;
mod launch_cli;
mod launch_scripts;
mod netns;
mod node_procs;
mod predict_cli;
mod record_cli;
mod render;
mod ros_interop;
mod sweep_cli;
mod train_cli;
