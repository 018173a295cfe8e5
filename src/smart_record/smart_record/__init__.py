"""Recordings of SMART runs: rosbag2 directories with MCAP storage, their replay and their report."""
