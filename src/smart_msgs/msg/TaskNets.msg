# The task nets the supervisor has loaded, latched on /smart/task_nets (reliable,
# transient local, depth 1) and published again whenever the set changes: the
# built-in nets, the shipped examples, those of its task folders (task_dirs) and
# those loaded at run time (/smart/load_task). Parallel arrays, one entry per net.

# Net names (what /smart/run_task and TaskState.net call them).
string[] names
# Where each came from: "built-in", "example", "task_dir" or "loaded".
string[] origins
# The load check's summary (places, transitions, actions, roles, parameters).
string[] summaries
# The PNML document of each net as it was checked (for drawing it).
string[] pnml
