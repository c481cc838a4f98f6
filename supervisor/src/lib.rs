//! Child processes that die with their parent and pass on SIGINT and SIGTERM: the one
//! supervisor behind `launch` (a team of node processes) and `predict` (one phase at a time).
