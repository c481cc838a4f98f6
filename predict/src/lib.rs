//! The prediction's phases: train one team over seeds, keep the seeds that learned,
//! run each as ROS 2 nodes, analyse the recorded rotations and write the verdict.
